//! `asv-plant`: the vessel process. Publishes `state_k`, waits for `cmd_k` (lockstep: however
//! long it takes, with a watchdog; realtime: until the command deadline, then the failsafe),
//! applies it over the tick and integrates. Started by `asv run`.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::{bail, Result};
use asv::node::{apply_rt_priority, die_with_parent, Handshake, NodeArgs};
use asv::tick::{Clock, CommandGate, MonotonicClock, Pacer, TickSchedule, Verdict};
use asv::wire::command_from_wire;
use asv_controller::ControllerKind;
use asv_ipc::samples::{AppliedSample, CommandSample, ControlSample, ReadySample, StateSample};
use asv_ipc::{monotonic_ns, termination_requested, Session};
use clap::Parser;

#[derive(Debug, Parser)]
#[command(name = "asv-plant", about = "ASV plant process (started by `asv run`)")]
struct Args {
    #[command(flatten)]
    node: NodeArgs,
    /// Epoch of the controller whose commands are accepted first.
    #[arg(long, default_value_t = 1)]
    epoch: u32,
    /// Kind of that controller (logged until its first command arrives).
    #[arg(long, default_value = "pid")]
    kind: String,
    /// Realtime: how long to busy-poll for `cmd_k` after publishing `state_k`, µs.
    #[arg(long, default_value_t = 1000)]
    spin_us: u64,
    /// Realtime: wake this many µs before each tick and spin to its start (0: timer only).
    #[arg(long, default_value_t = 200)]
    wake_early_us: u64,
}

/// Run control is looked at every this many ticks (a port access the tick path can spare).
const CONTROL_CHECK_TICKS: u64 = 8;

/// Lockstep: busy-poll this long for `cmd_k` before blocking (the controller answers in a few
/// µs when it is spinning itself).
const LOCKSTEP_SPIN_NS: u64 = 50_000;

fn main() -> ExitCode {
    asv::node::init_process_tracing();
    die_with_parent();
    let args = Args::parse();
    asv::node::exit_code(run(&args), "asv-plant")
}

fn run(args: &Args) -> Result<()> {
    let scenario = args.node.load_scenario()?;
    let kind = ControllerKind::from_name(&args.kind).ok_or_else(|| {
        asv::output::BadInput(format!("--kind: unknown controller {}", args.kind))
    })?;
    let session = Session::open(&args.node.prefix, "plant")?;
    let states = session.sender::<StateSample>()?;
    let applied_tx = session.sender::<AppliedSample>()?;
    let commands = session.receiver::<CommandSample>()?;
    let hs = Handshake::open(&session, ReadySample::PLANT, 0)?;
    apply_rt_priority(args.node.rt_priority, "plant");

    let mut plant = scenario.plant();
    let ticks = scenario.ticks();
    let mut gate = CommandGate::new(
        scenario.controller.pid.tau_max,
        scenario.realtime.failsafe,
        args.epoch,
        kind,
    );
    let t0 = hs.wait_for_start(Duration::from_secs(30))?;
    let clock = MonotonicClock;
    let schedule = TickSchedule::new(t0, scenario.dt, scenario.realtime.command_deadline);
    let pacer = Pacer::with_early_wake(
        &clock,
        schedule,
        args.node.spin_ns(args.wake_early_us * 1_000),
    );
    let spin_ns = args.node.spin_ns(args.spin_us * 1_000);
    let watchdog_ns = args.node.watchdog_ns();

    for k in 0..ticks {
        let t_wake = if args.node.lockstep {
            clock.now_ns()
        } else {
            pacer.wait_for_tick(k)
        };
        // Run control every CONTROL_CHECK_TICKS ticks: a switch is named at least that far
        // ahead (see `asv::node::SWITCH_LEAD_TICKS`), and a stop can wait that long.
        if k % CONTROL_CHECK_TICKS == 0 {
            let stop = hs.stop_requested(|c| {
                if c.kind == ControlSample::ACTIVATE_EPOCH {
                    gate.schedule_switch(c.epoch, c.tick);
                }
            })?;
            if stop || termination_requested() {
                bail!("stopped at tick {k}");
            }
        }
        let s = *plant.state();
        let t_state = monotonic_ns();
        states.send(StateSample {
            k,
            eta: s.eta.into(),
            nu: s.nu.into(),
            t_wake_ns: t_wake,
            t_publish_ns: t_state,
            flags: 0,
        })?;
        let cmd = if args.node.lockstep {
            wait_lockstep(&commands, &gate, k, t_state, spin_ns, watchdog_ns)?
        } else {
            wait_realtime(&commands, &gate, k, &schedule, t_state, spin_ns)?
        };
        let t_command = if cmd.is_some() { monotonic_ns() } else { 0 };
        let a = gate.decide(k, cmd.as_ref());
        if a.verdict == Verdict::Rejected {
            tracing::warn!(
                tick = k,
                "rejected a non-finite or out-of-range command; failsafe applied"
            );
        }
        // Only the recorder reads this, by polling: no wake-up needed.
        applied_tx.send_without_notify(AppliedSample {
            k,
            epoch: a.epoch,
            status: match a.verdict {
                Verdict::Applied => AppliedSample::STATUS_APPLIED,
                Verdict::DeadlineMiss => AppliedSample::STATUS_FAILSAFE_DEADLINE_MISS,
                Verdict::Rejected => AppliedSample::STATUS_FAILSAFE_REJECTED,
            },
            tau: a.tau,
            t_wake_ns: t_wake,
            t_state_publish_ns: t_state,
            t_command_ns: t_command,
        })?;
        plant.step(a.tau);
    }
    // The state after the last tick, flagged final: peers finish and exit.
    let s = *plant.state();
    let now = monotonic_ns();
    states.send(StateSample {
        k: ticks,
        eta: s.eta.into(),
        nu: s.nu.into(),
        t_wake_ns: now,
        t_publish_ns: now,
        flags: StateSample::FLAG_FINAL,
    })?;
    tracing::info!(
        ticks,
        misses = gate.deadline_misses(),
        rejected = gate.rejected(),
        "plant done"
    );
    Ok(())
}

/// Lockstep: waits for `cmd_k` of the active epoch however long it takes, spinning briefly
/// first; gives up after the watchdog's silence.
fn wait_lockstep(
    commands: &asv_ipc::Receiver<CommandSample>,
    gate: &CommandGate,
    k: u64,
    t_state: u64,
    spin_ns: u64,
    watchdog_ns: u64,
) -> Result<Option<asv::tick::IncomingCommand>> {
    let spin_until = t_state + spin_ns.min(LOCKSTEP_SPIN_NS);
    let give_up = t_state + watchdog_ns;
    loop {
        match commands.recv_spin_until_ns(spin_until, give_up.min(monotonic_ns() + 50_000_000))? {
            Some(c) => {
                let c = command_from_wire(&c);
                if gate.is_for(k, &c) {
                    return Ok(Some(c));
                }
            }
            None => {
                if termination_requested() {
                    bail!("terminated while waiting for cmd_{k}");
                }
                if monotonic_ns() >= give_up {
                    bail!(
                        "watchdog: no command for tick {k} within {:.1} s; the controller is gone",
                        watchdog_ns as f64 / 1e9
                    );
                }
            }
        }
    }
}

/// Realtime: busy-polls for `cmd_k` for `spin_ns` (it normally arrives within tens of µs),
/// then sleeps on the event until the command deadline; `None` means the deadline passed.
fn wait_realtime(
    commands: &asv_ipc::Receiver<CommandSample>,
    gate: &CommandGate,
    k: u64,
    schedule: &TickSchedule,
    t_state: u64,
    spin_ns: u64,
) -> Result<Option<asv::tick::IncomingCommand>> {
    let deadline = schedule.command_deadline_ns(k);
    let spin_until = (t_state + spin_ns).min(deadline);
    while let Some(c) = commands.recv_spin_until_ns(spin_until, deadline)? {
        let c = command_from_wire(&c);
        if gate.is_for(k, &c) {
            return Ok(Some(c));
        }
    }
    Ok(None)
}
