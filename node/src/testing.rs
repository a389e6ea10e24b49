//! A law through the real controller runtime, in one thread, without processes, shared memory
//! or sleeping: the harness for testing a controller (dora's `init_testing` is the model).
//!
//! [`run`] drives [`Instance`], the loop an `asv-controller` process runs, over ports that
//! close the loop in process: the plant of the scenario (or scripted states), its references,
//! the plant's [`CommandGate`] (so a non-finite or too large command is refused as in a run)
//! and a [`ManualClock`]. Lockstep: every tick waits for its command, and the same law gives
//! the same commands to the bit. What happens to the law is a [`Lifecycle`]: alone, swapped
//! in after a built-in law, swapped out for one, or restarted after a crash.
//!
//! ```
//! use asv_node::scenario::Scenario;
//! use asv_node::testing::{self, HarnessOptions, Lifecycle};
//! use asv_controller::ControllerKind;
//!
//! let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/circular.toml");
//! let scenario = Scenario::load(path.as_ref()).unwrap();
//! let options = HarnessOptions {
//!     ticks: Some(300),
//!     lifecycle: Lifecycle::SwapIn { from: ControllerKind::Pid, at: 200 },
//!     ..HarnessOptions::default()
//! };
//! let run = testing::run(&scenario, &options, || scenario.controller(ControllerKind::FuzzyPid))
//!     .unwrap();
//! assert_eq!(run.ticks.len(), 300);
//! assert!(run.ticks.iter().all(|t| t.verdict == testing::Verdict::Applied));
//! assert_eq!(run.ticks[199].epoch, 1); // the PID
//! assert_eq!(run.ticks[200].epoch, 2); // the law under test, from its first tick
//! ```

use anyhow::Result;
use asv_controller::{Controller, ControllerKind};
use asv_ipc::samples::{AppliedSample, CommandSample, ReferenceSample, StateSample};

use crate::controller::{
    heartbeat_ns, ControllerPorts, Exit, Instance, InstanceOptions, StateWait,
};
use crate::gate::CommandGate;
use crate::scenario::Scenario;
use crate::tick::{Clock, ManualClock};
use crate::wire::{command_from_wire, handover_to_wire, law_name, status_to_wire};

pub use crate::gate::Verdict;

/// What happens to the law under test during the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Lifecycle {
    /// It commands every tick.
    #[default]
    Alone,
    /// A built-in law commands until tick `at`; then the law takes over from it, from its
    /// command and hand-over state of tick `at − 1` (a swap in).
    SwapIn {
        /// The law before it.
        from: ControllerKind,
        /// The first tick the law commands.
        at: u64,
    },
    /// The law commands until tick `at`; then a built-in law takes over from it (a swap out).
    SwapOut {
        /// The law after it.
        to: ControllerKind,
        /// The first tick `to` commands.
        at: u64,
    },
    /// The law's instance dies after its command of tick `at − 1`, which its restart never
    /// sees; a fresh instance (the next call of `make`) resumes from what the plant applies.
    Restart {
        /// The first tick the restarted instance commands.
        at: u64,
    },
}

/// Where the states come from.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum States {
    /// The scenario's plant, stepped under each applied command (closed loop).
    #[default]
    Plant,
    /// These `(eta, nu)`, one per tick, whatever is commanded (open loop); the run has as
    /// many ticks.
    Scripted(Vec<([f64; 3], [f64; 3])>),
}

/// How [`run`] runs.
#[derive(Debug, Clone, PartialEq)]
pub struct HarnessOptions {
    /// Ticks to run (default: the scenario's; with scripted states, as many as there are).
    pub ticks: Option<u64>,
    /// What happens to the law.
    pub lifecycle: Lifecycle,
    /// Where the states come from.
    pub states: States,
    /// The supervisor asks for a stop once the loop has reached this tick (the runtime looks
    /// every [`crate::controller::CONTROL_CHECK_TICKS`] ticks).
    pub stop_at: Option<u64>,
    /// States published late: `(tick, ns)`; the runtime waits, saying it is alive, and gives
    /// up after `watchdog_ns`.
    pub late_states: Vec<(u64, u64)>,
    /// The lockstep watchdog, ns.
    pub watchdog_ns: u64,
}

impl Default for HarnessOptions {
    fn default() -> Self {
        Self {
            ticks: None,
            lifecycle: Lifecycle::Alone,
            states: States::Plant,
            stop_at: None,
            late_states: Vec::new(),
            watchdog_ns: 10_000_000_000,
        }
    }
}

/// One tick as the plant applied it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickOutcome {
    /// Tick.
    pub k: u64,
    /// The state the controller was given.
    pub eta: [f64; 3],
    /// Its velocities.
    pub nu: [f64; 3],
    /// The reference of the tick.
    pub eta_ref: [f64; 3],
    /// The tracking error, as `log.csv` has it ([`asv_controller::tracking_error`]).
    pub error: [f64; 3],
    /// The force applied over the tick.
    pub tau: [f64; 3],
    /// The epoch whose command that is (the last accepted one under a failsafe).
    pub epoch: u32,
    /// Why the plant applied it.
    pub verdict: Verdict,
}

/// How one controller instance ended.
#[derive(Debug, Clone, PartialEq)]
pub struct InstanceExit {
    /// Its epoch: 1 for the first, one more for each swap or restart.
    pub epoch: u32,
    /// Its law's name.
    pub law: String,
    /// The runtime's verdict, or its error (a watchdog, say).
    pub exit: Result<Exit, String>,
}

/// What a harness run gives back.
#[derive(Debug, Clone, PartialEq)]
pub struct HarnessRun {
    /// Every tick the plant applied, in order.
    pub ticks: Vec<TickOutcome>,
    /// Every command the instances sent, in order.
    pub commands: Vec<CommandSample>,
    /// How each instance ended, in epoch order.
    pub exits: Vec<InstanceExit>,
    /// How often the runtime said it was alive while it waited.
    pub heartbeats: u32,
}

/// Why a harness run could not be made.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum HarnessError {
    /// The law's name is not a valid controller name.
    #[error("controller name `{0}`: must be 1 to 32 lowercase letters, digits or `-`, starting with a letter")]
    Name(String),
    /// The lifecycle's tick lies outside the run.
    #[error("lifecycle: tick {at} is not inside the run's {ticks} ticks")]
    Tick {
        /// The lifecycle's tick.
        at: u64,
        /// The run's ticks.
        ticks: u64,
    },
}

/// Runs the law `make` gives through the controller runtime, as `options` say. `make` is
/// called once, and once more for a [`Lifecycle::Restart`].
pub fn run<C: Controller>(
    scenario: &Scenario,
    options: &HarnessOptions,
    mut make: impl FnMut() -> C,
) -> Result<HarnessRun, HarnessError> {
    let ticks = match &options.states {
        States::Plant => options.ticks.unwrap_or_else(|| scenario.ticks()),
        States::Scripted(s) => options.ticks.unwrap_or(s.len() as u64).min(s.len() as u64),
    };
    let clock = ManualClock::at(1_000_000_000);
    let mut lp = Loop::new(scenario, options, ticks, &clock);
    let at = match options.lifecycle {
        Lifecycle::Alone => None,
        Lifecycle::SwapIn { at, .. }
        | Lifecycle::SwapOut { at, .. }
        | Lifecycle::Restart { at } => Some(at),
    };
    if let Some(at) = at.filter(|at| *at == 0 || *at >= ticks) {
        return Err(HarnessError::Tick { at, ticks });
    }
    if let Some(at) = at {
        lp.gate.schedule_switch(2, at);
    }
    let first = match options.lifecycle {
        Lifecycle::SwapIn { from, .. } => lp.instance(scenario.controller(from), 1, options)?,
        _ => lp.instance(make(), 1, options)?,
    };
    let ended = first.exit.is_err() || matches!(first.exit, Ok(Exit::Final | Exit::Stopped));
    let mut exits = vec![first];
    if !ended {
        lp.hand_over(matches!(options.lifecycle, Lifecycle::Restart { .. }));
        let second = match options.lifecycle {
            Lifecycle::SwapOut { to, .. } => lp.instance(scenario.controller(to), 2, options)?,
            _ => lp.instance(make(), 2, options)?,
        };
        exits.push(second);
    }
    Ok(HarnessRun {
        ticks: lp.outcomes,
        commands: lp.sent,
        exits,
        heartbeats: lp.heartbeats,
    })
}

/// The run in process: the plant's side of every port.
struct Loop<'a> {
    scenario: &'a Scenario,
    clock: &'a ManualClock,
    plant: asv_plant::Plant,
    reference: asv_reference::Reference,
    scripted: Option<&'a [([f64; 3], [f64; 3])]>,
    gate: CommandGate,
    ticks: u64,
    stop_at: Option<u64>,
    late: &'a [(u64, u64)],
    /// The tick whose state is out (or `ticks`: the final state).
    k: u64,
    /// The state of tick `k`, until an instance takes it.
    out: Option<StateSample>,
    /// When the state of tick `k` is published (later than now for a late one).
    due_ns: u64,
    /// The final state has been taken: nothing more will come.
    final_taken: bool,
    /// References handed out so far.
    next_ref: u64,
    /// What the watch ports of a standby show: commands and applied samples.
    watch_commands: Vec<CommandSample>,
    watch_applied: Vec<AppliedSample>,
    watching: bool,
    outcomes: Vec<TickOutcome>,
    sent: Vec<CommandSample>,
    heartbeats: u32,
}

impl<'a> Loop<'a> {
    fn new(
        scenario: &'a Scenario,
        options: &'a HarnessOptions,
        ticks: u64,
        clock: &'a ManualClock,
    ) -> Self {
        let tau_max = scenario.controller.pid.tau_max;
        let mut lp = Self {
            scenario,
            clock,
            plant: scenario.plant(),
            reference: scenario.reference(),
            scripted: match &options.states {
                States::Scripted(s) => Some(s),
                States::Plant => None,
            },
            gate: CommandGate::new(tau_max, scenario.realtime.failsafe, 1),
            ticks,
            stop_at: options.stop_at,
            late: &options.late_states,
            k: 0,
            out: None,
            due_ns: 0,
            final_taken: false,
            next_ref: 0,
            watch_commands: Vec::new(),
            watch_applied: Vec::new(),
            // An instance watches until the plant has applied one of its commands.
            watching: true,
            outcomes: Vec::with_capacity(ticks as usize),
            sent: Vec::new(),
            heartbeats: 0,
        };
        lp.publish_state();
        lp
    }

    /// Runs one instance of `law` as `epoch` until it ends.
    fn instance<L: Controller>(
        &mut self,
        law: L,
        epoch: u32,
        options: &HarnessOptions,
    ) -> Result<InstanceExit, HarnessError> {
        let name = law.name();
        let wire = law_name(name).ok_or_else(|| HarnessError::Name(name.to_string()))?;
        let law_text = name.to_string();
        let s = self.scenario;
        let opts = InstanceOptions {
            epoch,
            activate_at: None,
            lockstep: true,
            no_spin: true,
            wake_early_ns: 0,
            wait: StateWait::Block,
            watchdog_ns: options.watchdog_ns,
            heartbeat_ns: heartbeat_ns(s.realtime.hang_timeout),
            dt: s.dt,
            command_deadline: s.realtime.command_deadline,
            #[cfg(feature = "fault-injection")]
            fault: None,
        };
        let clock = self.clock;
        let exit = Instance::new(law, wire, Ports(self), clock, opts)
            .run()
            .map_err(|e| format!("{e:#}"));
        Ok(InstanceExit {
            epoch,
            law: law_text,
            exit,
        })
    }

    /// The next instance starts in standby: it sees the newest applied sample and, unless
    /// the previous one died (`crashed`), its newest command; the state it missed is out
    /// again.
    fn hand_over(&mut self, crashed: bool) {
        // (Until now, both watch buffers kept only their newest sample.)
        if crashed {
            self.watch_commands.clear();
        }
        self.watching = true;
        // A new instance gets the references from the tick out on (the service's history).
        self.next_ref = self.k;
        self.publish_state();
    }

    /// Puts the state of tick `k` out (the final state past the last tick).
    fn publish_state(&mut self) {
        let (eta, nu) = self.state_of(self.k);
        let mut s = StateSample {
            k: self.k,
            eta,
            nu,
            active_epoch: self.gate.active_epoch(self.k),
            ..StateSample::default()
        };
        if self.k >= self.ticks {
            s.flags |= StateSample::FLAG_FINAL;
        }
        let late = self.late.iter().find(|(k, _)| *k == self.k);
        self.due_ns = self.clock.now_ns() + late.map_or(0, |(_, ns)| *ns);
        self.out = Some(s);
    }

    fn state_of(&self, k: u64) -> ([f64; 3], [f64; 3]) {
        match self.scripted {
            Some(s) => s.get(k as usize).copied().unwrap_or_default(),
            None => {
                let s = self.plant.state();
                (s.eta.into(), s.nu.into())
            }
        }
    }

    /// The state out, once it is due.
    fn take_state(&mut self, until_ns: u64) -> Option<StateSample> {
        // Nothing out (a command the gate did not take): the wait runs out, so a law that
        // never commands ends with the runtime's watchdog, not a hang.
        let due = if self.out.is_some() {
            self.due_ns
        } else {
            u64::MAX
        };
        if self.clock.now_ns() < due {
            self.clock.sleep_until_ns(until_ns.min(due));
        }
        if self.clock.now_ns() < due {
            return None;
        }
        let s = self.out.take();
        self.final_taken |= s.is_some_and(|s| s.is_final());
        s
    }

    /// A command reaches the plant: the gate decides; for the tick out, the plant applies
    /// and steps, and the next state goes out.
    fn command(&mut self, c: CommandSample) {
        self.sent.push(c);
        // Once nobody watches, keep only the newest (what a new subscriber gets from
        // iceoryx2's history of 1).
        self.watch_commands.push(c);
        if !self.watching {
            self.watch_commands.drain(..self.watch_commands.len() - 1);
        }
        // Only the tick's command of the epoch active then; anything else is dropped unseen.
        if c.k != self.k || c.epoch != self.gate.active_epoch(self.k) {
            return;
        }
        let incoming = command_from_wire(&c);
        let a = self.gate.decide(self.k, Some(&incoming));
        let (eta, nu) = self.state_of(self.k);
        let r = self.reference.at(self.scenario.time_of(self.k));
        self.outcomes.push(TickOutcome {
            k: self.k,
            eta,
            nu,
            eta_ref: r.eta,
            error: asv_controller::tracking_error(&r.eta, &eta),
            tau: a.tau,
            epoch: a.epoch,
            verdict: a.verdict,
        });
        self.watch_applied.push(AppliedSample {
            k: self.k,
            epoch: a.epoch,
            status: status_to_wire(a.verdict),
            tau: a.tau,
            source_k: a.source_tick.unwrap_or(AppliedSample::NO_SOURCE),
            handover: handover_to_wire(&a.handover),
            ..AppliedSample::default()
        });
        if !self.watching {
            self.watch_applied.drain(..self.watch_applied.len() - 1);
        }
        self.plant.step(a.tau);
        self.k += 1;
        self.publish_state();
    }

    fn references(&mut self, f: &mut dyn FnMut(ReferenceSample)) {
        let upto = (self.k + crate::REFERENCE_LOOKAHEAD).min(self.ticks);
        while self.next_ref < upto {
            let k = self.next_ref;
            let r = self.reference.at(self.scenario.time_of(k));
            f(ReferenceSample {
                k,
                eta_ref: r.eta,
                eta_ref_dot: r.eta_dot,
                eta_ref_ddot: r.eta_ddot,
                ..ReferenceSample::default()
            });
            self.next_ref += 1;
        }
    }
}

/// An instance's view of the [`Loop`].
struct Ports<'l, 'a>(&'l mut Loop<'a>);

impl ControllerPorts for Ports<'_, '_> {
    fn wait_for_start(&mut self) -> Result<u64> {
        Ok(self.0.clock.now_ns())
    }
    fn drain_states(&mut self, f: &mut dyn FnMut(StateSample)) -> Result<()> {
        let now = self.0.clock.now_ns();
        if let Some(s) = self.0.take_state(now) {
            f(s);
        }
        Ok(())
    }
    fn recv_state(&mut self, _spin_until_ns: u64, until_ns: u64) -> Result<Option<StateSample>> {
        Ok(self.0.take_state(until_ns))
    }
    fn drain_references(&mut self, f: &mut dyn FnMut(ReferenceSample)) -> Result<()> {
        self.0.references(f);
        Ok(())
    }
    fn recv_reference(&mut self, _: u64, until_ns: u64) -> Result<Option<ReferenceSample>> {
        // Every reference there is was handed out by `drain_references`: the wait runs out.
        self.0.clock.sleep_until_ns(until_ns);
        Ok(None)
    }
    fn drain_watch(
        &mut self,
        commands: &mut dyn FnMut(CommandSample),
        applied: &mut dyn FnMut(AppliedSample),
    ) -> Result<()> {
        if self.0.watching {
            self.0.watch_commands.drain(..).for_each(&mut *commands);
            self.0.watch_applied.drain(..).for_each(&mut *applied);
        }
        Ok(())
    }
    fn watching(&self) -> bool {
        self.0.watching
    }
    fn stop_watching(&mut self) {
        self.0.watching = false;
    }
    fn send_command(&mut self, command: CommandSample) -> Result<()> {
        self.0.command(command);
        Ok(())
    }
    fn heartbeat(&mut self) -> Result<()> {
        self.0.heartbeats = self.0.heartbeats.saturating_add(1);
        Ok(())
    }
    fn stop_requested(&mut self) -> Result<bool> {
        Ok(self.0.stop_at.is_some_and(|t| self.0.k >= t))
    }
    fn terminated(&self) -> bool {
        // Nothing is left to wait for once the final state is out and taken.
        self.0.out.is_none() && self.0.final_taken
    }
}

#[cfg(test)]
mod tests;
