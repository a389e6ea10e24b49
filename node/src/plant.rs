//! The plant process (`asv-plant`, built in `plant/node/`). Publishes `state_k` (naming the controller epoch whose
//! command it accepts), waits for `cmd_k` (lockstep: however long it takes, with a watchdog;
//! realtime: until the command deadline, then the failsafe), applies it over the tick and
//! integrates. Started by `asv run`.

use std::process::ExitCode;
use std::time::Duration;

use crate::tick::{
    Clock, CommandGate, IncomingCommand, MonotonicClock, Pacer, TickSchedule, Verdict,
};
use crate::wire::{command_from_wire, handover_to_wire};
use crate::{apply_rt_priority, die_with_parent, Handshake, NodeArgs};
use anyhow::{bail, Result};
use asv_ipc::samples::{AppliedSample, CommandSample, ControlSample, ReadySample, StateSample};
use asv_ipc::{monotonic_ns, termination_requested, Receiver, Sender, Session};
use clap::Parser;

/// Lockstep: run control is looked at every this many ticks (a port access the tick path can
/// spare) and whenever a wait for a command takes long. Realtime looks every tick.
const LOCKSTEP_CONTROL_CHECK_TICKS: u64 = 8;

/// Lockstep: busy-poll this long for `cmd_k` before blocking (the controller answers in a few
/// µs when it is spinning itself).
const LOCKSTEP_SPIN_NS: u64 = 50_000;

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
    /// Realtime: wake this many µs before each tick and spin to its start (0: timer only).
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

/// The plant's ports.
struct Ports {
    states: Sender<StateSample>,
    applied: Sender<AppliedSample>,
    commands: Receiver<CommandSample>,
    hs: Handshake,
}

fn run(args: &Args) -> Result<()> {
    let scenario = args.node.load_scenario()?;
    let session = Session::open(&args.node.prefix, "plant")?;
    let ports = Ports {
        states: session.sender::<StateSample>()?,
        applied: session.sender::<AppliedSample>()?,
        commands: session.receiver::<CommandSample>()?,
        hs: Handshake::open(&session, ReadySample::PLANT, 0, Default::default())?,
    };
    apply_rt_priority(args.node.rt_priority, "plant");

    let mut plant = scenario.plant();
    let ticks = scenario.ticks();
    let mut gate = CommandGate::new(
        scenario.controller.pid.tau_max,
        scenario.realtime.failsafe,
        args.epoch,
    );
    for (k, e) in &args.switches {
        gate.schedule_switch(*e, *k);
    }
    let t0 = ports.hs.wait_for_start(Duration::from_secs(30))?;
    let clock = MonotonicClock;
    let schedule = TickSchedule::new(t0, scenario.dt, scenario.realtime.command_deadline);
    let pacer = Pacer::with_early_wake(
        &clock,
        schedule,
        args.node.spin_ns(args.wake_early_us * 1_000),
    );
    let spin_ns = args.node.spin_ns(args.spin_us * 1_000);
    let watchdog_ns = args.node.watchdog_ns();
    let lockstep = args.node.lockstep;
    let mut skipped_since: Option<u64> = None;

    for k in 0..ticks {
        let t_wake = if lockstep {
            clock.now_ns()
        } else {
            pacer.wait_for_tick(k)
        };
        if !lockstep || k % LOCKSTEP_CONTROL_CHECK_TICKS == 0 {
            check_control(&ports.hs, &mut gate, k)?;
        }
        // Behind the schedule (the plant was stopped, or starved of CPU) past this tick's
        // command deadline: skip the tick under the failsafe instead of replaying it late with
        // a controller that has moved on; the loop is back on its schedule within a tick.
        let behind = !lockstep && t_wake > schedule.command_deadline_ns(k);
        let s = *plant.state();
        let mut state = StateSample {
            k,
            eta: s.eta.into(),
            nu: s.nu.into(),
            t_wake_ns: t_wake,
            t_publish_ns: 0,
            flags: if behind { StateSample::FLAG_SKIPPED } else { 0 },
            active_epoch: gate.active_epoch(k),
        };
        let t_state = monotonic_ns();
        state.t_publish_ns = t_state;
        let a = if behind {
            // For the record only: nobody is woken for it.
            ports.states.send_without_notify(state)?;
            if skipped_since.is_none() {
                skipped_since = Some(k);
            }
            gate.skip(k)
        } else {
            if let Some(from) = skipped_since.take() {
                // The supervisor warns, at most once a second: a warning per skip would block
                // the loop on a full stderr pipe on the very hosts where ticks are skipped.
                tracing::debug!("behind schedule: skipped ticks {from}..{}", k - 1);
            }
            ports.states.send(state)?;
            let cmd = if lockstep {
                wait_lockstep(&ports, &mut gate, &mut state, spin_ns, watchdog_ns)?
            } else {
                wait_realtime(&ports.commands, &gate, k, &schedule, t_state, spin_ns)?
            };
            let a = gate.decide(k, cmd.as_ref());
            if a.verdict == Verdict::Rejected {
                // Per tick, so debug only: the supervisor counts and reports rejections.
                tracing::debug!(
                    tick = k,
                    "rejected a non-finite or out-of-range command; failsafe applied"
                );
            }
            a
        };
        let t_command = if a.verdict == Verdict::Applied {
            monotonic_ns()
        } else {
            0
        };
        // Only the recorder (and a restarting controller) read this, by polling: no wake-up.
        ports.applied.send_without_notify(AppliedSample {
            k,
            epoch: a.epoch,
            status: match a.verdict {
                Verdict::Applied => AppliedSample::STATUS_APPLIED,
                Verdict::DeadlineMiss => AppliedSample::STATUS_FAILSAFE_DEADLINE_MISS,
                Verdict::Rejected => AppliedSample::STATUS_FAILSAFE_REJECTED,
                Verdict::Skipped => AppliedSample::STATUS_SKIPPED,
            },
            tau: a.tau,
            t_wake_ns: t_wake,
            t_state_publish_ns: state.t_publish_ns,
            t_command_ns: t_command,
            source_k: a.source_tick.unwrap_or(AppliedSample::NO_SOURCE),
            handover: handover_to_wire(&a.handover),
        })?;
        plant.step(a.tau);
    }
    // The state after the last tick, flagged final: peers finish and exit.
    let s = *plant.state();
    let now = monotonic_ns();
    ports.states.send(StateSample {
        k: ticks,
        eta: s.eta.into(),
        nu: s.nu.into(),
        t_wake_ns: now,
        t_publish_ns: now,
        flags: StateSample::FLAG_FINAL,
        active_epoch: gate.active_epoch(ticks),
    })?;
    tracing::info!(
        ticks,
        misses = gate.deadline_misses(),
        rejected = gate.rejected(),
        skipped = gate.skipped(),
        "plant done"
    );
    Ok(())
}

/// Applies run control: a STOP (or SIGTERM) ends the run; ACTIVATE_EPOCH switches the accepted
/// controller from its tick, or from tick `k` when that has passed (or is 0: "as soon as
/// possible"). Returns whether the epoch accepted at `k` changed.
fn check_control(hs: &Handshake, gate: &mut CommandGate, k: u64) -> Result<bool> {
    let before = gate.active_epoch(k);
    let stop = hs.stop_requested(|c| {
        if c.kind == ControlSample::ACTIVATE_EPOCH {
            // tick 0: as soon as possible, `arg` ticks from now (a swap gives the outgoing
            // controller the ticks it has already begun; a restart after a death needs none).
            let from = if c.tick == 0 {
                k + c.arg
            } else {
                c.tick.max(k)
            };
            gate.schedule_switch(c.epoch, from);
        }
    })?;
    if stop || termination_requested() {
        bail!("stopped at tick {k}");
    }
    Ok(gate.active_epoch(k) != before)
}

/// Lockstep: waits for `cmd_k` of the active epoch however long it takes, spinning briefly
/// first. While it waits it watches run control, so a restarted controller can be activated
/// for this very tick (then `state_k` is published again, naming the new epoch). Gives up
/// after the watchdog's silence.
fn wait_lockstep(
    ports: &Ports,
    gate: &mut CommandGate,
    state: &mut StateSample,
    spin_ns: u64,
    watchdog_ns: u64,
) -> Result<Option<IncomingCommand>> {
    let k = state.k;
    let t_state = state.t_publish_ns;
    let spin_until = t_state + spin_ns.min(LOCKSTEP_SPIN_NS);
    let mut give_up = t_state + watchdog_ns;
    loop {
        let slice_end = give_up.min(monotonic_ns() + 20_000_000);
        match ports.commands.recv_spin_until_ns(spin_until, slice_end)? {
            Some(c) => {
                let c = command_from_wire(&c);
                if gate.is_for(k, &c) {
                    return Ok(Some(c));
                }
            }
            None => {
                // Waiting on the controller, alive: the supervisor tells a hung controller
                // from a stopped plant by these.
                ports.hs.heartbeat()?;
                if check_control(&ports.hs, gate, k)? {
                    // A restarted controller resumes from the applied command: hand it the
                    // newest one (the publisher's history) before it sees its first state.
                    ports.applied.update_connections()?;
                    state.active_epoch = gate.active_epoch(k);
                    state.t_publish_ns = monotonic_ns();
                    ports.states.send(*state)?;
                    give_up = state.t_publish_ns + watchdog_ns;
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
    commands: &Receiver<CommandSample>,
    gate: &CommandGate,
    k: u64,
    schedule: &TickSchedule,
    t_state: u64,
    spin_ns: u64,
) -> Result<Option<IncomingCommand>> {
    let deadline = schedule.command_deadline_ns(k);
    let spin_until = (t_state + spin_ns).min(deadline);
    let mut dropped: Option<(u64, u32)> = None;
    while let Some(c) = commands.recv_spin_until_ns(spin_until, deadline)? {
        let c = command_from_wire(&c);
        if gate.is_for(k, &c) {
            return Ok(Some(c));
        }
        dropped = Some((c.k, c.epoch));
    }
    tracing::debug!(
        tick = k,
        epoch = gate.active_epoch(k),
        "deadline miss; last command seen (tick, epoch): {dropped:?}"
    );
    Ok(None)
}
