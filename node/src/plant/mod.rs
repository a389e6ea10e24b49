//! The plant process (`asv-plant`, built in `plant/node/`). Publishes `state_k` (naming the controller epoch whose
//! command it accepts), waits for `cmd_k` (lockstep: however long it takes, with a watchdog;
//! realtime: until the command deadline, then the failsafe), applies it over the tick and
//! integrates. Started by `asv run`.

use std::process::ExitCode;

mod ports;
#[cfg(test)]
mod tests;
pub mod tick_loop;

use anyhow::Result;
use clap::Parser;

use crate::gate::CommandGate;
use crate::tick::MonotonicClock;
use crate::{apply_rt_priority, die_with_parent, NodeArgs};
pub use ports::{IpcPlantPorts, PlantPorts};
pub use tick_loop::{PlantLoop, PlantLoopOptions};

#[derive(Debug, Parser)]
#[command(name = "asv-plant", about = "ASV plant process (started by `asv run`)")]
struct Args {
    #[command(flatten)]
    node: NodeArgs,
    /// Epoch of the controller whose commands are accepted first.
    #[arg(long, default_value_t = 1)]
    epoch: u32,
    /// Scheduled switch: from tick K on, accept epoch E (`K=E`; repeatable).
    #[arg(long = "switch", value_parser = parse_switch)]
    switches: Vec<(u64, u32)>,
    /// Realtime: how long to busy-poll for `cmd_k` after publishing `state_k`, µs.
    #[arg(long, default_value_t = 1000)]
    spin_us: u64,
    /// Realtime: wake this many µs before each tick and spin to its start, at first: then the
    /// margin follows the timer's measured lateness (50 µs to 2 ms; 0: timer only).
    #[arg(long, default_value_t = 200)]
    wake_early_us: u64,
}

fn parse_switch(s: &str) -> Result<(u64, u32), String> {
    let (k, e) = s.split_once('=').ok_or("expected TICK=EPOCH")?;
    Ok((
        k.parse().map_err(|e| format!("tick: {e}"))?,
        e.parse().map_err(|e| format!("epoch: {e}"))?,
    ))
}

/// The whole process: arguments, loop, exit code.
pub fn main() -> ExitCode {
    asv_ipc::owner_only_umask();
    crate::init_process_tracing();
    die_with_parent();
    let args = Args::parse();
    let result = run(&args);
    crate::clean_up_if_orphaned(&args.node.prefix);
    crate::exit_code(result, "asv-plant")
}

fn run(args: &Args) -> Result<()> {
    args.node.apply_cpu("plant")?;
    let scenario = args.node.load_scenario()?;
    let ports = IpcPlantPorts::open(&args.node.prefix)?;
    apply_rt_priority(args.node.rt_priority, "plant");
    let mut gate = CommandGate::new(
        scenario.controller.pid.tau_max,
        scenario.realtime.failsafe,
        args.epoch,
    );
    for (k, e) in &args.switches {
        gate.schedule_switch(*e, *k);
    }
    let opts = PlantLoopOptions {
        ticks: scenario.ticks(),
        dt: scenario.dt,
        command_deadline: scenario.realtime.command_deadline,
        lockstep: args.node.lockstep,
        wake_early_ns: args.node.spin_ns(args.wake_early_us * 1_000),
        spin_ns: args.node.spin_ns(args.spin_us * 1_000),
        watchdog_ns: args.node.watchdog_ns(),
    };
    let clock = MonotonicClock;
    PlantLoop::new(scenario.plant(), gate, ports, &clock, opts).run()
}
