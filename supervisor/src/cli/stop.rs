//! `asv stop`: a graceful stop of a running session, as Ctrl-C at its supervisor (the partial
//! log kept under its final names, metrics and timing written, children stopped, shared memory
//! removed), for a run started in another terminal, by a script or under `nohup`.

use std::time::{Duration, Instant};

use anyhow::Result;

/// How long `asv stop` waits for the session to end: its children get a few seconds each to
/// leave, and its files are synced.
const STOP_TIMEOUT: Duration = Duration::from_secs(60);
/// How often it looks.
const POLL: Duration = Duration::from_millis(50);

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The session (its run id, from `asv status`); default: the only running one.
    #[arg(long)]
    run: Option<String>,
}

/// Asks the session's supervisor to stop (SIGINT, after checking that the pid is still the
/// process that registered the session) and waits until it has ended; 0 once it has.
pub fn run(args: Args) -> Result<()> {
    let session = asv::live::swap::find_session(args.run.as_deref())?;
    asv::live::stop::interrupt(&session)?;
    let started = Instant::now();
    while session.is_live() {
        if started.elapsed() > STOP_TIMEOUT {
            anyhow::bail!(
                "{}: asked to stop, but still running after {} s (pid {})",
                session.run,
                STOP_TIMEOUT.as_secs(),
                session.pid
            );
        }
        std::thread::sleep(POLL);
    }
    match &session.out {
        Some(out) => outln!("{}: stopped; its folder is {}", session.run, out.display()),
        None => outln!("{}: stopped", session.run),
    }
    Ok(())
}
