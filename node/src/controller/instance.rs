//! One controller instance's loop: standby, shadowing, take-over, resume and the ticks it
//! commands, over [`ControllerPorts`] and a [`Clock`] so that tests drive it without
//! processes or sleeping.
//!
//! Every `state_k` names the epoch the plant accepts. An instance of a later epoch waits in
//! standby, watching the active instance's commands; at the first tick that names its epoch
//! it takes over the previous instance's state from `cmd_{k−1}` (bumpless), or, when there is
//! none (the previous one died), resumes from the command the plant applies. An instance of
//! an earlier epoch has been superseded and exits.

use std::time::Duration;

use anyhow::{bail, Result};
use asv_controller::{ControlInput, Controller, Predecessor};
use asv_ipc::samples::{
    AppliedSample, CommandSample, ControllerName, ReferenceSample, StateSample,
};

use super::ports::ControllerPorts;
use super::ring::RefRing;
use crate::spin::SpinGovernor;
use crate::tick::{sleep_before, Clock, TickSchedule, WakeMargin};
use crate::wire::{command_to_wire, handover_from_wire};

/// Run control (stop) is looked at every this many ticks, not every tick: it is a port
/// access the tick path can do without.
pub const CONTROL_CHECK_TICKS: u64 = 16;

/// A standby instance of a scheduled swap in lockstep polls at this period instead of being
/// woken by every state (lockstep ticks come far faster than a person could swap).
pub const STANDBY_POLL: Duration = Duration::from_micros(200);
/// A standby blocks at most this long per look at its ports, so that it notices a stop.
pub const STANDBY_SLICE: Duration = Duration::from_millis(20);
/// Lockstep: spin this long for the next state before blocking on its event.
pub const LOCKSTEP_SPIN: Duration = Duration::from_micros(50);
/// Polling for a late reference, before blocking.
pub const REFERENCE_SPIN: Duration = Duration::from_micros(20);
/// Realtime, [`StateWait::Hybrid`]: poll for the state until this long after `t_k`, then
/// block on its event (the plant publishes within a few µs of `t_k` unless it is late
/// itself, and then polling would only burn the CPU it needs).
pub const HYBRID_SPIN: Duration = Duration::from_micros(200);

/// How a realtime controller waits for `state_k` (`--wait`; docs/realtime.md compares them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StateWait {
    /// Block on the state's event from the end of the previous tick: no early wake-up, no
    /// spin; the least CPU, the plant's notification wakes it.
    Block,
    /// Sleep until an adaptive margin before `t_k`, then poll until the state comes (up to
    /// half a tick, then block).
    Poll,
    /// Sleep until an adaptive margin before `t_k`, poll until 200 µs after it, then block.
    // The 200 µs is HYBRID_SPIN; written out because this text is also `--help`'s, where a
    // rustdoc link would show as markup (a test checks both).
    Hybrid,
}

/// How an instance is run (from its arguments and the scenario).
#[derive(Debug, Clone, Copy)]
pub struct InstanceOptions {
    /// Its epoch (1 for the first; every swap or restart adds one).
    pub epoch: u32,
    /// A scheduled swap's first tick (the standby idles until shortly before).
    pub activate_at: Option<u64>,
    /// Lockstep: no pacing, wait for peers however long it takes.
    pub lockstep: bool,
    /// Never busy-poll.
    pub no_spin: bool,
    /// Realtime: wake this long before each tick and poll for the state at first, then as
    /// long as the timer's measured lateness asks for, ns (0: no spin).
    pub wake_early_ns: u64,
    /// Realtime: how to wait for the state.
    pub wait: StateWait,
    /// Give up when a peer has said nothing for this long, ns.
    pub watchdog_ns: u64,
    /// Say "alive" at least this often while waiting, ns.
    pub heartbeat_ns: u64,
    /// Sampling time, s.
    pub dt: f64,
    /// The plant's command deadline as a fraction of the tick.
    pub command_deadline: f64,
    /// A deliberate failure (fault tests only).
    #[cfg(feature = "fault-injection")]
    pub fault: Option<super::fault::Fault>,
}

/// Why an instance ended without an error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// The plant published its final state: the run is over.
    Final,
    /// A later epoch took over at this tick.
    Superseded {
        /// The tick of the state that named the later epoch.
        tick: u64,
        /// That epoch.
        by: u32,
    },
    /// The supervisor said stop.
    Stopped,
}

/// Where the loop is: whether this instance commands, whether it still re-synchronises
/// with the command the plant holds, and the tick it waits for next.
#[derive(Debug, Default)]
struct Phase {
    active: bool,
    resyncing: bool,
    next_k: u64,
}

/// What an instance keeps of the running loop to take over from.
#[derive(Debug, Default)]
struct Watch {
    /// The newest command of another epoch.
    last_command: Option<CommandSample>,
    /// The newest applied command.
    last_applied: Option<AppliedSample>,
    /// The plant has applied a command of this instance's epoch.
    own_applied: bool,
}

impl Watch {
    /// Reads what the watch ports have; the law follows the accepted commands' hand-over
    /// state ([`Controller::seed`]).
    fn update<C: Controller, P: ControllerPorts>(
        &mut self,
        ports: &mut P,
        own: u32,
        law: &mut C,
    ) -> Result<()> {
        let last_command = &mut self.last_command;
        let last_applied = &mut self.last_applied;
        let own_applied = &mut self.own_applied;
        ports.drain_watch(
            &mut |c| {
                if c.epoch != own && last_command.is_none_or(|l| c.k >= l.k) {
                    *last_command = Some(c);
                }
            },
            &mut |a| {
                *own_applied |= a.epoch == own && a.status == AppliedSample::STATUS_APPLIED;
                if a.source_k != AppliedSample::NO_SOURCE {
                    if let Some(h) = handover_from_wire(&a.handover) {
                        law.seed(a.source_k, &h);
                    }
                }
                *last_applied = Some(a);
            },
        )
    }
}

/// A controller instance: its law, its ports, its clock.
pub struct Instance<'a, C: Controller, P: ControllerPorts, K: Clock> {
    law: C,
    name: ControllerName,
    ports: P,
    clock: &'a K,
    opts: InstanceOptions,
    refs: RefRing,
    watch: Watch,
    last_heartbeat_ns: u64,
    /// Realtime: the early wake-up before each tick, learnt from the timer's overshoot.
    margin: WakeMargin,
    /// Realtime, `poll` and `hybrid`: whether polling pays on this host now (else the tick
    /// blocks, as `block` does).
    spins: SpinGovernor,
    /// A [`super::fault::Fault::Stall`] has been served.
    #[cfg(feature = "fault-injection")]
    stalled: bool,
}

impl<'a, C: Controller, P: ControllerPorts, K: Clock> Instance<'a, C, P, K> {
    /// An instance of `law` (whose name is valid: see [`asv_controller::is_valid_name`]).
    pub fn new(
        law: C,
        name: ControllerName,
        ports: P,
        clock: &'a K,
        opts: InstanceOptions,
    ) -> Self {
        Self {
            law,
            name,
            ports,
            clock,
            opts,
            refs: RefRing::default(),
            watch: Watch::default(),
            last_heartbeat_ns: 0,
            margin: match opts.wake_early_ns {
                0 => WakeMargin::fixed(0),
                ns => WakeMargin::adaptive(ns),
            },
            spins: SpinGovernor::default(),
            #[cfg(feature = "fault-injection")]
            stalled: false,
        }
    }

    /// Realtime: what the spin governor decided for the polling waits.
    pub fn spins(&self) -> &SpinGovernor {
        &self.spins
    }

    /// Its ports (tests look at what it sent).
    pub fn ports(&self) -> &P {
        &self.ports
    }

    /// Waits for the start, then runs until the run ends for this instance.
    pub fn run(&mut self) -> Result<Exit> {
        let t0 = self.ports.wait_for_start()?;
        let schedule = TickSchedule::new(t0, self.opts.dt, self.opts.command_deadline);
        let mut phase = Phase::default();
        let polls = !self.opts.lockstep && self.opts.wait != StateWait::Block;
        loop {
            // Polling that is preempted costs more than it saves (see `crate::spin`): such a
            // tick blocks instead.
            let governed = polls && phase.active;
            let spin = governed && self.spins.spin();
            let delay_before = if governed {
                self.clock.run_delay_ns()
            } else {
                0
            };
            if spin {
                // Every process knows the schedule: wake just before t_k and poll, instead of
                // being woken from sleep by the plant's notification.
                sleep_before(
                    self.clock,
                    &mut self.margin,
                    schedule.tick_start_ns(phase.next_k),
                );
            }
            let state = if self.ports.watching() && !phase.active {
                self.standby_state()?
            } else {
                self.wait_state(&schedule, phase.next_k, spin || !governed)?
            };
            let t_receive_state = self.clock.now_ns();
            if let Some(exit) = self.exit_at(&state, phase.active) {
                return Ok(exit);
            }
            let k = state.k;
            if state.is_skipped() {
                // The plant was behind and skipped this tick (nobody answers it); say we are
                // alive, since no command will.
                self.heartbeat_if_due(t_receive_state)?;
                phase.next_k = k + 1;
                continue;
            }
            if state.active_epoch != self.opts.epoch {
                // Not ours yet: a standby (it shadows the active controller in realtime).
                if !self.opts.lockstep {
                    self.shadow(&state)?;
                }
                continue;
            }
            if k % CONTROL_CHECK_TICKS == 0 && self.ports.stop_requested()? {
                tracing::info!(epoch = self.opts.epoch, "stopped by the supervisor");
                return Ok(Exit::Stopped);
            }
            self.command(&state, t_receive_state, &mut phase)?;
            phase.next_k = k + 1;
            if governed {
                let delay = self.clock.run_delay_ns().saturating_sub(delay_before);
                self.spins.observe(spin, delay);
            }
        }
    }

    /// Whether `state` ends this instance: the final state, or one that names another epoch
    /// (once active: any other; before that: a newer one, unless this is a scheduled standby
    /// whose tick has not come, since a restart of the active controller before then leaves
    /// the swap scheduled). Logs why, once, as it exits.
    fn exit_at(&self, state: &StateSample, active: bool) -> Option<Exit> {
        let epoch = self.opts.epoch;
        if state.is_final() {
            tracing::info!(
                epoch,
                wake_margin_us = self.margin.margin_ns() / 1_000,
                wake_overshoot_p999_us = self.margin.quantile_ns() / 1_000,
                spin_contended_ticks = self.spins.contended_ticks(),
                spin_held_ticks = self.spins.held_ticks(),
                "final state received; controller done"
            );
            return Some(Exit::Final);
        }
        let waiting_for_its_tick = !active && self.opts.activate_at.is_some_and(|t| state.k < t);
        let superseded = state.active_epoch != epoch
            && (active || (state.active_epoch > epoch && !waiting_for_its_tick));
        if !superseded {
            return None;
        }
        tracing::info!(
            epoch,
            tick = state.k,
            "superseded by epoch {}; exiting",
            state.active_epoch
        );
        Some(Exit::Superseded {
            tick: state.k,
            by: state.active_epoch,
        })
    }

    /// A skipped tick gets no command, so the heartbeat says we are alive (at most every
    /// `heartbeat_ns`).
    fn heartbeat_if_due(&mut self, now_ns: u64) -> Result<()> {
        if now_ns.saturating_sub(self.last_heartbeat_ns) > self.opts.heartbeat_ns {
            self.ports.heartbeat()?;
            self.last_heartbeat_ns = now_ns;
        }
        Ok(())
    }

    /// One commanded tick: `ref_k`, the law's tau for (eta, nu) and the reference, pinned to
    /// the held command while re-synchronising, then `cmd_k` on the wire.
    fn command(
        &mut self,
        state: &StateSample,
        t_receive_state: u64,
        phase: &mut Phase,
    ) -> Result<()> {
        let k = state.k;
        let epoch = self.opts.epoch;
        let reference = self.reference(k)?;
        let input = input_of(state, &reference, self.opts.dt);
        let pinned = if !phase.active || phase.resyncing {
            self.join(&input, phase)?
        } else {
            None
        };
        let mut cmd = self.law.step(&input);
        if let Some(tau) = pinned {
            // The held command, to the bit; the law's own output differs from it by
            // rounding only (its state was set up so).
            cmd.tau = tau;
        }
        if phase.resyncing {
            self.law.observe(&input);
        }
        #[cfg(feature = "fault-injection")]
        self.inject_fault(k, &mut cmd)?;
        let t_receive = self.clock.now_ns().max(t_receive_state);
        let mut sample =
            command_to_wire(k, epoch, self.name, &cmd, &self.law.handover(), t_receive);
        sample.t_publish_ns = self.clock.now_ns();
        self.ports.send_command(sample)
    }

    /// Becoming (or staying, while re-synchronising) the active instance. Until the plant
    /// has applied one of our commands (a swap's or a restart's first ones may miss their
    /// deadlines on a busy host, and the plant holds the old command meanwhile), take over
    /// afresh every tick, from the previous instance's state when we hold its command of the
    /// tick before, else from the command the plant holds: so the first command it applies
    /// from us continues what it applied, however many of ours came too late. Returns the
    /// tau to send pinned, if any.
    fn join(&mut self, input: &ControlInput, phase: &mut Phase) -> Result<Option<[f64; 3]>> {
        let mut pinned = None;
        self.watch
            .update(&mut self.ports, self.opts.epoch, &mut self.law)?;
        if self.watch.own_applied {
            // The plant applies our commands: from here on the law runs freely.
            phase.resyncing = false;
        } else {
            pinned = self.take_over(input, phase.active);
            phase.resyncing = true;
        }
        if !phase.resyncing {
            self.ports.stop_watching();
        }
        phase.active = true;
        Ok(pinned)
    }

    /// Standby in realtime: shadow the active controller. Take over its state and publish
    /// what we would command (the plant drops other epochs' commands unseen), so that
    /// connections, pages and caches are warm when our first real tick comes; the supervisor
    /// activates us only after it has seen these.
    fn shadow(&mut self, state: &StateSample) -> Result<()> {
        let refs = &mut self.refs;
        self.ports.drain_references(&mut |r| refs.insert(r))?;
        let Some(r) = self.refs.get(state.k).copied() else {
            return Ok(());
        };
        if !self.ports.watching() {
            return Ok(());
        }
        self.watch
            .update(&mut self.ports, self.opts.epoch, &mut self.law)?;
        let input = input_of(state, &r, self.opts.dt);
        self.law.observe(&input);
        self.take_over(&input, false);
        let cmd = self.law.step(&input);
        let now = self.clock.now_ns();
        let mut sample = command_to_wire(
            state.k,
            self.opts.epoch,
            self.name,
            &cmd,
            &self.law.handover(),
            now,
        );
        sample.t_publish_ns = self.clock.now_ns();
        self.ports.send_command(sample)
    }

    /// The first tick this instance commands: continue from the previous instance's state
    /// after `cmd_{k−1}` when it was received (swap), else resume from the command the plant
    /// applies now (restart after a failure). Returns the command to send first when it is
    /// pinned to the applied one (restart). `announce`: log what it did (not while shadowing).
    fn take_over(&mut self, input: &ControlInput, announce: bool) -> Option<[f64; 3]> {
        let k = input.k;
        if k == 0 {
            return None;
        }
        if let Some(c) = self.watch.last_command.filter(|c| c.k + 1 == k) {
            if let Some(name) = c.name.as_str() {
                let previous = Predecessor {
                    name,
                    handover: handover_from_wire(&c.handover).unwrap_or_default(),
                    tau: c.tau,
                };
                self.law.take_over(&previous, input);
                if announce {
                    tracing::info!(tick = k, "took over from epoch {} ({name})", c.epoch);
                }
                return None;
            }
        }
        // Nothing applied that this instance could see: the plant holds zero.
        let tau = self.watch.last_applied.map_or([0.0; 3], |a| a.tau);
        self.law.resume(input, &tau);
        if announce {
            tracing::info!(tick = k, "resumed from the applied command {tau:?}");
        }
        Some(tau)
    }

    /// Standby: the newest state, keeping an eye on the active instance's commands. A
    /// scheduled standby in lockstep polls slowly until shortly before its tick.
    fn standby_state(&mut self) -> Result<StateSample> {
        let epoch = self.opts.epoch;
        loop {
            let mut newest: Option<StateSample> = None;
            self.ports.drain_states(&mut |s| newest = Some(s))?;
            self.watch.update(&mut self.ports, epoch, &mut self.law)?;
            if let Some(s) = newest {
                return Ok(s);
            }
            if self.ports.terminated() || self.ports.stop_requested()? {
                bail!("stopped while in standby");
            }
            let far = self.opts.activate_at.is_some();
            if self.opts.lockstep && far {
                self.clock
                    .sleep_until_ns(self.clock.now_ns() + STANDBY_POLL.as_nanos() as u64);
            } else {
                let until = self.clock.now_ns() + STANDBY_SLICE.as_nanos() as u64;
                if let Some(s) = self.ports.recv_state(0, until)? {
                    let mut newest = s;
                    self.ports.drain_states(&mut |s| newest = s)?;
                    self.watch.update(&mut self.ports, epoch, &mut self.law)?;
                    return Ok(newest);
                }
            }
        }
    }

    /// Waits for the next state: lockstep spins briefly then blocks; realtime polls as
    /// [`StateWait`] says (unless `spin` is off), then blocks, with a heartbeat every
    /// `heartbeat_ns`. Gives up after the watchdog's silence (lockstep).
    fn wait_state(&mut self, schedule: &TickSchedule, k: u64, spin: bool) -> Result<StateSample> {
        let start = self.clock.now_ns();
        let spin_until = if self.opts.no_spin || !spin {
            0
        } else if self.opts.lockstep {
            start + LOCKSTEP_SPIN.as_nanos() as u64
        } else {
            let t_k = schedule.tick_start_ns(k);
            match self.opts.wait {
                StateWait::Block => 0,
                StateWait::Poll => t_k + schedule.period_ns / 2,
                StateWait::Hybrid => t_k + HYBRID_SPIN.as_nanos() as u64,
            }
        };
        let give_up = start + self.opts.watchdog_ns;
        let mut first = true;
        loop {
            if !first {
                self.ports.heartbeat()?;
            }
            first = false;
            let slice = give_up.min(self.clock.now_ns() + self.opts.heartbeat_ns);
            if let Some(s) = self.ports.recv_state(spin_until, slice)? {
                // A state re-published for the same tick (the plant switched epochs while
                // waiting) or an old one: take the newest.
                let mut newest = s;
                if s.k < k {
                    self.ports.drain_states(&mut |s| newest = s)?;
                }
                return Ok(newest);
            }
            if self.ports.terminated() {
                bail!("terminated while waiting for state_{k}");
            }
            if self.clock.now_ns() >= give_up && self.opts.lockstep {
                bail!(
                    "watchdog: no state for tick {k} within {:.1} s; the plant is gone",
                    self.opts.watchdog_ns as f64 / 1e9
                );
            }
        }
    }

    /// `ref_k`: from the ring, else from the port, else waited for (the reference generator
    /// is behind, or being restarted), with heartbeats: waiting on a peer is not a hang.
    fn reference(&mut self, k: u64) -> Result<ReferenceSample> {
        if let Some(r) = self.refs.get(k) {
            return Ok(*r);
        }
        let refs = &mut self.refs;
        self.ports.drain_references(&mut |r| refs.insert(r))?;
        if let Some(r) = self.refs.get(k) {
            return Ok(*r);
        }
        let give_up = self.clock.now_ns() + self.opts.watchdog_ns;
        loop {
            self.ports.heartbeat()?;
            let now = self.clock.now_ns();
            let slice = give_up.min(now + self.opts.heartbeat_ns);
            let spin = now + REFERENCE_SPIN.as_nanos() as u64;
            if let Some(r) = self.ports.recv_reference(spin, slice)? {
                self.refs.insert(r);
                let refs = &mut self.refs;
                self.ports.drain_references(&mut |r| refs.insert(r))?;
                if let Some(r) = self.refs.get(k) {
                    return Ok(*r);
                }
            }
            if self.ports.terminated() {
                bail!("terminated while waiting for ref_{k}");
            }
            if self.clock.now_ns() >= give_up {
                let (n, min, max) = self.refs.span();
                bail!(
                    "watchdog: no reference for tick {k} (have {n} between {min:?} and {max:?}); the reference generator is gone"
                );
            }
        }
    }

    #[cfg(feature = "fault-injection")]
    fn inject_fault(&mut self, k: u64, cmd: &mut asv_controller::Command) -> Result<()> {
        use super::fault::Fault;
        match self.opts.fault {
            Some(Fault::Crash(n)) if k >= n => {
                eprintln!("asv-controller: injected crash at tick {k}");
                std::process::abort();
            }
            Some(Fault::Hang(n)) if k >= n => {
                eprintln!("asv-controller: injected hang at tick {k}");
                while !self.ports.terminated() {
                    self.clock.sleep_until_ns(self.clock.now_ns() + 10_000_000);
                }
                bail!("terminated while hanging");
            }
            Some(Fault::Nan(n)) if k >= n => cmd.tau = [f64::NAN; 3],
            Some(Fault::Stall(n)) if k >= n && !self.stalled => {
                eprintln!("asv-controller: injected stall at tick {k}");
                let until = self.clock.now_ns() + super::fault::STALL.as_nanos() as u64;
                self.clock.sleep_until_ns(until);
                self.stalled = true;
            }
            _ => {}
        }
        Ok(())
    }
}

/// The law's input for `state_k` and `ref_k`.
fn input_of(state: &StateSample, r: &ReferenceSample, dt: f64) -> ControlInput {
    ControlInput {
        k: state.k,
        dt,
        eta: state.eta,
        nu: state.nu,
        eta_ref: r.eta_ref,
        eta_ref_dot: r.eta_ref_dot,
        eta_ref_ddot: r.eta_ref_ddot,
    }
}
