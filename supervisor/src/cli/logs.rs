//! `asv logs`: what the processes of a run wrote to their stderr, and the supervisor's log, as
//! the run folder's `logs/` keeps them (asv_run_folder::logs), for a finished run or a live
//! one (`--run ID`), as `dora logs` and `ros2` users expect.

use std::path::PathBuf;

use anyhow::Result;
use asv::output::BadInput;
use asv_run_folder::logs::{read_log, LOG_NAMES};

#[derive(Debug, clap::Args)]
#[command(override_usage = "asv logs DIR [PROCESS]\n       asv logs --run ID [PROCESS]")]
pub struct Args {
    /// A run folder, or with --run the process.
    #[arg(value_name = "DIR", required_unless_present = "run")]
    dir: Option<String>,
    /// One process's log only: supervisor, plant, controller, reference or bridge.
    #[arg(value_name = "PROCESS")]
    process: Option<String>,
    /// A running session (its run id, from `asv status`) instead of a folder.
    #[arg(long)]
    run: Option<String>,
}

/// Prints the run's logs: one, or each in turn behind a `==> name <==` line, as `tail` does.
pub fn run(mut args: Args) -> Result<()> {
    if args.run.is_some() {
        // `asv logs --run ID plant`: the one positional is the process.
        if args.process.is_some() {
            return Err(BadInput("--run: give a run id or a folder, not both".into()).into());
        }
        args.process = args.dir.take();
    }
    if let Some(p) = &args.process {
        if !LOG_NAMES.contains(&p.as_str()) {
            return Err(BadInput(format!(
                "{p}: not a process of a run (one of {})",
                LOG_NAMES.join(", ")
            ))
            .into());
        }
    }
    let dir = match &args.dir {
        Some(d) => PathBuf::from(d),
        None => {
            let run = &args.run;
            let session = asv::live::swap::find_session(run.as_deref())?;
            session.out.ok_or_else(|| {
                BadInput(format!(
                    "{}: has no folder yet (it makes one at tick 0)",
                    session.run
                ))
            })?
        }
    };
    if !dir.is_dir() {
        return Err(BadInput(format!("{}: not a run folder", dir.display())).into());
    }
    let names: Vec<&str> = match &args.process {
        Some(p) => vec![p.as_str()],
        None => LOG_NAMES.to_vec(),
    };
    let mut any = false;
    for name in &names {
        let Some(text) = read_log(&dir, name).map_err(BadInput)? else {
            continue;
        };
        if names.len() > 1 {
            outln!("==> {name} <==");
        }
        out!("{text}");
        any = true;
    }
    if !any {
        let which = args.process.as_deref().unwrap_or("any process");
        return Err(BadInput(format!("{}: no log of {which} (logs/)", dir.display())).into());
    }
    Ok(())
}
