//! `asv swap`: hot-swap the controller of a running session.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Result;
use asv_controller::ControllerKind;

use super::KindParser;

/// How long `asv swap` waits for the session to confirm (or refuse) the swap.
const SWAP_TIMEOUT: Duration = Duration::from_secs(15);

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The new controller's kind (pid or fuzzy-pid); optional with a `--bin` that names its
    /// own law.
    #[arg(value_parser = KindParser, required_unless_present_any = ["bin", "remote"])]
    kind: Option<ControllerKind>,
    /// The session (its run id, from `asv status`); default: the only running one.
    #[arg(long)]
    run: Option<String>,
    /// Another controller binary to start: a build of asv-controller (give KIND), or a
    /// controller of your own over asv-node (docs/controller-protocol.md).
    #[arg(long)]
    bin: Option<PathBuf>,
    /// Take the new controller's settings from this scenario file.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Hand the loop to the controller NAME that joined from another host (`asv join`).
    #[arg(long, value_name = "NAME", conflicts_with_all = ["kind", "bin", "scenario"])]
    remote: Option<String>,
}

/// Asks the session to swap and prints its answer. The caller's own input (the binary, the
/// scenario) is checked before the session is looked for.
pub fn run(args: Args) -> Result<()> {
    let req = match &args.remote {
        Some(name) => asv::live::join::remote_swap_request(name)?,
        None => {
            asv::live::swap::swap_request(args.kind, args.bin.as_deref(), args.scenario.as_deref())?
        }
    };
    let session = asv::live::swap::find_session(args.run.as_deref())?;
    let done = asv::live::swap::request_swap(&session, req, SWAP_TIMEOUT)?;
    outln!("{}: {}", session.run, done.message);
    Ok(())
}
