//! The reference generator process (`asv-reference`, built in `reference/node/`). References
//! are pure functions of time, so it runs ahead of the loop by [`REFERENCE_LOOKAHEAD`] ticks,
//! publishing in batches paced by the plant's progress (it never needs a wake-up per tick).
//! Started by `asv run`.

mod ports;
pub mod publish_loop;
#[cfg(test)]
mod tests;

use std::process::ExitCode;

use anyhow::Result;
use clap::Parser;

use crate::tick::MonotonicClock;
use crate::{apply_rt_priority, die_with_parent, NodeArgs, REFERENCE_LOOKAHEAD};
pub use ports::{IpcReferencePorts, ReferencePorts};
pub use publish_loop::{ReferenceLoop, ReferenceLoopOptions};

/// How often the generator looks at the plant's progress in lockstep, µs.
pub const LOCKSTEP_POLL_US: u64 = 1_000;
/// How often it looks in realtime, µs: 5 ticks of 10 ms, well inside the look-ahead.
pub const REALTIME_POLL_US: u64 = 50_000;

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
    args.node.apply_cpu("reference")?;
    let scenario = args.node.load_scenario()?;
    let ports = IpcReferencePorts::open(&args.node.prefix)?;
    apply_rt_priority(args.node.rt_priority, "reference");
    let default_poll = if args.node.lockstep {
        LOCKSTEP_POLL_US
    } else {
        REALTIME_POLL_US
    };
    let opts = ReferenceLoopOptions {
        ticks: scenario.ticks(),
        lookahead: REFERENCE_LOOKAHEAD,
        poll_ns: 1_000 * args.poll_us.unwrap_or(default_poll),
        period_ns: (!args.node.lockstep).then(|| (scenario.dt * 1e9).round() as u64),
    };
    let clock = MonotonicClock;
    let reference = scenario.reference();
    ReferenceLoop::new(&reference, &|k| scenario.time_of(k), ports, &clock, opts).run()
}
