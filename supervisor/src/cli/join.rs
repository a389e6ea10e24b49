//! `asv join`: run a controller on this host for a run on another (docs/remote.md).

use std::path::PathBuf;

use anyhow::Result;
use asv::output::BadInput;
use asv_controller::ControllerKind;

use super::{bin_dir_or_default, KindParser};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The vessel's endpoint, as its `asv run --remote listen=…` gives it: tcp/ADDR:PORT.
    endpoint: String,
    /// The run's id on the vessel (asv run prints it; `asv status` there lists it).
    #[arg(long)]
    run: String,
    /// A built-in law (pid or fuzzy-pid); with --controller-bin, passed to it as --kind.
    #[arg(long, value_parser = KindParser, required_unless_present = "controller_bin")]
    controller: Option<ControllerKind>,
    /// Your own controller binary or script over asv-node (docs/controller-protocol.md).
    #[arg(long)]
    controller_bin: Option<PathBuf>,
    /// The name `asv swap --remote NAME` hands the loop to (default: the law's name, or the
    /// binary's file name).
    #[arg(long)]
    name: Option<String>,
    /// The credentials file (`user:password` lines, 0600, yours), as the vessel's.
    #[arg(long, value_name = "FILE")]
    credentials: Option<PathBuf>,
    /// Folder of asv-controller and asv-bridge (default: beside asv).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
}

/// Joins and keeps the controller in the run until it ends.
pub fn run(args: Args) -> Result<()> {
    let run = asv::live::swap::parse_run_id(&args.run)?;
    let controller_bin = match &args.controller_bin {
        Some(p) => Some(asv::live::swap::controller_bin(p, "--controller-bin")?),
        None => None,
    };
    let default_name = match (&args.controller, &controller_bin) {
        (Some(k), None) => k.name().to_string(),
        (_, Some(b)) => b
            .file_stem()
            .map(|n| {
                n.to_string_lossy()
                    .replace(|c: char| !c.is_ascii_alphanumeric(), "-")
            })
            .unwrap_or_else(|| "remote".into()),
        (None, None) => "remote".into(),
    };
    let name = args.name.unwrap_or(default_name);
    if !asv_controller::is_valid_name(&name) {
        return Err(BadInput(format!(
            "--name {name:?}: not a controller name (1-{} of A-Z a-z 0-9 _ . -)",
            asv_controller::MAX_NAME_LEN
        ))
        .into());
    }
    let bin_dir = bin_dir_or_default(args.bin_dir)?;
    let bridge = asv::live::run::remote::find_bridge(&bin_dir).map_err(BadInput)?;
    let opts = asv::live::join::JoinOptions {
        endpoint: args.endpoint,
        run,
        credentials: args.credentials,
        name,
        kind: args.controller,
        controller_bin,
        bin_dir,
        bridge,
    };
    asv::live::join::join(&opts, &mut |line| eprintln!("asv join: {line}"))
}
