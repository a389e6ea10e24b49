//! The reference generator process (`asv-reference`, built in `reference/node/`). References are pure functions of time,
//! so it runs ahead of the loop by `REFERENCE_LOOKAHEAD` ticks, publishing in batches paced by
//! the plant's progress (it never needs a wake-up per tick). Started by `asv run`.

use std::process::ExitCode;
use std::time::Duration;

use crate::{apply_rt_priority, die_with_parent, Handshake, NodeArgs, REFERENCE_LOOKAHEAD};
use anyhow::{bail, Result};
use asv_ipc::samples::{ReadySample, ReferenceSample, StateSample};
use asv_ipc::{monotonic_ns, termination_requested, Session};
use clap::Parser;

#[derive(Debug, Parser)]
#[command(
    name = "asv-reference",
    about = "ASV reference generator process (started by `asv run`)"
)]
struct Args {
    #[command(flatten)]
    node: NodeArgs,
    /// How often to look at the plant's progress and top up the references, µs (default:
    /// 1 ms in lockstep, 50 ms in realtime, both well inside the look-ahead).
    #[arg(long)]
    poll_us: Option<u64>,
}

/// The whole process: arguments, loop, exit code.
pub fn main() -> ExitCode {
    asv_ipc::owner_only_umask();
    crate::init_process_tracing();
    die_with_parent();
    let args = Args::parse();
    crate::exit_code(run(&args), "asv-reference")
}

fn run(args: &Args) -> Result<()> {
    let scenario = args.node.load_scenario()?;
    let session = Session::open(&args.node.prefix, "reference")?;
    let out = session.sender::<ReferenceSample>()?;
    let progress = session.poller::<StateSample>(asv_ipc::RECORDER_BUFFER)?;
    let hs = Handshake::open(&session, ReadySample::REFERENCE, 0, Default::default())?;
    apply_rt_priority(args.node.rt_priority, "reference");
    let reference = scenario.reference();
    let ticks = scenario.ticks();
    hs.wait_for_start(Duration::from_secs(30))?;
    let poll_ns = 1_000
        * args
            .poll_us
            .unwrap_or(if args.node.lockstep { 1_000 } else { 50_000 });

    let mut next = 0u64; // next tick to publish
    let mut seen = 0u64; // latest tick the plant has published a state for
    let mut done = false;
    loop {
        let target = (seen + REFERENCE_LOOKAHEAD).min(ticks);
        let published = next < target;
        while next < target {
            let r = reference.at(scenario.time_of(next));
            out.send_without_notify(ReferenceSample {
                k: next,
                eta_ref: r.eta,
                eta_ref_dot: r.eta_dot,
                eta_ref_ddot: r.eta_ddot,
                t_publish_ns: monotonic_ns(),
            })?;
            next += 1;
        }
        if published {
            out.notify()?;
        } else {
            // A controller started late (swap, restart) gets its history on a send; there may
            // be none coming, so serve it now.
            out.update_connections()?;
            out.notify()?;
        }
        if done {
            return Ok(());
        }
        if termination_requested() {
            bail!("terminated");
        }
        if hs.stop_requested(|_| {})? {
            return Ok(());
        }
        asv_ipc::sleep_until_ns(monotonic_ns() + poll_ns)?;
        progress.drain(&mut |s| {
            seen = seen.max(s.k);
            done |= s.is_final();
        })?;
    }
}
