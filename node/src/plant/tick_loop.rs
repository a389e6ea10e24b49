//! The plant's loop over [`PlantPorts`] and a [`Clock`]: publish `state_k` (naming the epoch
//! it accepts), wait for `cmd_k` (lockstep: however long it takes, with a watchdog; realtime:
//! until the command deadline, then the failsafe), apply it over the tick and integrate.

use anyhow::{bail, Result};
use asv_ipc::samples::{AppliedSample, ControlSample, StateSample};
use asv_plant::Plant;

use super::ports::PlantPorts;
use crate::gate::{AppliedCommand, CommandGate, IncomingCommand, Verdict};
use crate::spin::SpinGovernor;
use crate::tick::{Clock, Pacer, TickSchedule, WakeMargin};
use crate::wire::{command_from_wire, handover_to_wire};

/// Lockstep: run control is looked at every this many ticks (a port access the tick path can
/// spare) and whenever a wait for a command takes long. Realtime looks every tick.
pub const LOCKSTEP_CONTROL_CHECK_TICKS: u64 = 8;
/// Lockstep: busy-poll this long for `cmd_k` before blocking (the controller answers in a
/// few µs when it is spinning itself), ns.
pub const LOCKSTEP_SPIN_NS: u64 = 50_000;
/// Lockstep: while waiting for a command, look at run control and send a heartbeat this
/// often, ns.
pub const LOCKSTEP_SLICE_NS: u64 = 20_000_000;
/// Lockstep: the plant stays within this many ticks of what the recorder has drained.
pub use asv_ipc::RECORDER_LEAD;

/// How the loop runs (from the arguments and the scenario).
#[derive(Debug, Clone, Copy)]
pub struct PlantLoopOptions {
    /// Ticks to run.
    pub ticks: u64,
    /// Tick period, s.
    pub dt: f64,
    /// The command deadline as a fraction of the tick.
    pub command_deadline: f64,
    /// Lockstep: no pacing, wait for the command however long it takes.
    pub lockstep: bool,
    /// Realtime: wake this long before each tick at first and spin to its start, then as
    /// long as the timer's measured lateness asks for; ns (0: sleep right up to the tick).
    pub wake_early_ns: u64,
    /// Realtime: busy-poll this long for `cmd_k` after publishing `state_k`, ns.
    pub spin_ns: u64,
    /// Lockstep: give up when the controller has said nothing for this long, ns.
    pub watchdog_ns: u64,
}

/// The plant process's loop.
pub struct PlantLoop<'a, P: PlantPorts, K: Clock> {
    plant: Plant,
    gate: CommandGate,
    ports: P,
    clock: &'a K,
    opts: PlantLoopOptions,
    /// Lockstep: the recorder's newest drain mark (every tick below it is recorded).
    recorded: u64,
    /// Lockstep: how often the loop waited for the recorder.
    recorder_waits: u64,
    /// Realtime: whether this tick's spins pay on this host now.
    spins: SpinGovernor,
}

impl<'a, P: PlantPorts, K: Clock> PlantLoop<'a, P, K> {
    /// A loop stepping `plant` under the commands `gate` lets through.
    pub fn new(
        plant: Plant,
        gate: CommandGate,
        ports: P,
        clock: &'a K,
        opts: PlantLoopOptions,
    ) -> Self {
        Self {
            plant,
            gate,
            ports,
            clock,
            opts,
            recorded: 0,
            recorder_waits: 0,
            spins: SpinGovernor::default(),
        }
    }

    /// Lockstep: how often the loop waited for the recorder to catch up.
    pub fn recorder_waits(&self) -> u64 {
        self.recorder_waits
    }

    /// Realtime: what the spin governor decided.
    pub fn spins(&self) -> &SpinGovernor {
        &self.spins
    }

    /// Its ports (tests look at what it published).
    pub fn ports(&self) -> &P {
        &self.ports
    }

    /// Its gate (tests look at the counts).
    pub fn gate(&self) -> &CommandGate {
        &self.gate
    }

    /// Waits for the start and runs every tick, then publishes the final state.
    pub fn run(&mut self) -> Result<()> {
        let t0 = self.ports.wait_for_start()?;
        let schedule = TickSchedule::new(t0, self.opts.dt, self.opts.command_deadline);
        let margin = match self.opts.wake_early_ns {
            0 => WakeMargin::fixed(0),
            ns => WakeMargin::adaptive(ns),
        };
        let mut pacer = Pacer::with_margin(self.clock, schedule, margin);
        let lockstep = self.opts.lockstep;
        let mut skipped_since: Option<u64> = None;
        // Realtime: the run delay at the end of the previous tick; one read per tick.
        let mut delay_mark = if lockstep {
            0
        } else {
            self.clock.run_delay_ns()
        };
        for k in 0..self.opts.ticks {
            let spin = self.spins.spin();
            let t_wake = if lockstep {
                self.clock.now_ns()
            } else {
                pacer.wait_for_tick_as(k, spin)
            };
            if !lockstep || k % LOCKSTEP_CONTROL_CHECK_TICKS == 0 {
                self.check_control(k)?;
            }
            if lockstep && k % LOCKSTEP_CONTROL_CHECK_TICKS == 0 {
                self.keep_behind_recorder(k)?;
            }
            // Behind the schedule (the plant was stopped, or starved of CPU) past this tick's
            // command deadline: skip the tick under the failsafe instead of replaying it late
            // with a controller that has moved on; the loop is back on schedule within a tick.
            let behind = !lockstep && t_wake > schedule.command_deadline_ns(k);
            let mut state = self.state_sample(k, t_wake, behind);
            let a = if behind {
                // For the record only: nobody is woken for it.
                self.ports.publish_state(state, false)?;
                skipped_since.get_or_insert(k);
                self.gate.skip(k)
            } else {
                if let Some(from) = skipped_since.take() {
                    // The supervisor warns, at most once a second: a warning per skip would
                    // block the loop on a full stderr pipe on the very hosts that skip ticks.
                    tracing::debug!("behind schedule: skipped ticks {from}..{}", k - 1);
                }
                self.answer(&mut state, &schedule, spin)?
            };
            self.apply(&a, t_wake, &state)?;
            if !lockstep {
                let delay = self.clock.run_delay_ns();
                self.spins.observe(spin, delay.saturating_sub(delay_mark));
                delay_mark = delay;
            }
        }
        self.finish(&pacer)
    }

    /// `state_k`: eta and nu now, the wake-up time, and the epoch the gate accepts at `k`
    /// (flagged skipped when the loop is `behind`).
    fn state_sample(&self, k: u64, t_wake: u64, behind: bool) -> StateSample {
        let s = *self.plant.state();
        StateSample {
            k,
            eta: s.eta.into(),
            nu: s.nu.into(),
            t_wake_ns: t_wake,
            t_publish_ns: self.clock.now_ns(),
            flags: if behind { StateSample::FLAG_SKIPPED } else { 0 },
            active_epoch: self.gate.active_epoch(k),
        }
    }

    /// A tick on schedule: publish `state_k` (waking the controllers), wait for `cmd_k` as
    /// the mode says and let the gate decide what is applied.
    fn answer(
        &mut self,
        state: &mut StateSample,
        schedule: &TickSchedule,
        spin: bool,
    ) -> Result<AppliedCommand> {
        let k = state.k;
        self.ports.publish_state(*state, true)?;
        let cmd = if self.opts.lockstep {
            self.wait_lockstep(state)?
        } else {
            self.wait_realtime(k, schedule, state.t_publish_ns, spin)?
        };
        let a = self.gate.decide(k, cmd.as_ref());
        if a.verdict == Verdict::Rejected {
            // Per tick, so debug only: the supervisor counts and reports rejections.
            tracing::debug!(
                tick = k,
                "rejected a non-finite or out-of-range command; failsafe applied"
            );
        }
        Ok(a)
    }

    /// Publishes what the gate decided for `state` (the record and the next controller's
    /// hand-over) and integrates the plant over the tick under its tau.
    fn apply(&mut self, a: &AppliedCommand, t_wake: u64, state: &StateSample) -> Result<()> {
        let t_command = if a.verdict == Verdict::Applied {
            self.clock.now_ns()
        } else {
            0
        };
        self.ports.publish_applied(AppliedSample {
            k: state.k,
            epoch: a.epoch,
            status: crate::wire::status_to_wire(a.verdict),
            tau: a.tau,
            t_wake_ns: t_wake,
            t_state_publish_ns: state.t_publish_ns,
            t_command_ns: t_command,
            source_k: a.source_tick.unwrap_or(AppliedSample::NO_SOURCE),
            handover: handover_to_wire(&a.handover),
        })?;
        self.plant.step(a.tau);
        Ok(())
    }

    /// The state after the last tick, flagged final: peers finish and exit. Then the run's
    /// counts, once.
    fn finish(&mut self, pacer: &Pacer<'_, K>) -> Result<()> {
        let ticks = self.opts.ticks;
        let s = *self.plant.state();
        let now = self.clock.now_ns();
        self.ports.publish_state(
            StateSample {
                k: ticks,
                eta: s.eta.into(),
                nu: s.nu.into(),
                t_wake_ns: now,
                t_publish_ns: now,
                flags: StateSample::FLAG_FINAL,
                active_epoch: self.gate.active_epoch(ticks),
            },
            true,
        )?;
        tracing::info!(
            ticks,
            misses = self.gate.deadline_misses(),
            rejected = self.gate.rejected(),
            skipped = self.gate.skipped(),
            recorder_waits = self.recorder_waits,
            wake_margin_us = pacer.margin().margin_ns() / 1_000,
            wake_overshoot_p999_us = pacer.margin().quantile_ns() / 1_000,
            spin_contended_ticks = self.spins.contended_ticks(),
            spin_held_ticks = self.spins.held_ticks(),
            "plant done"
        );
        Ok(())
    }

    /// Applies run control: a STOP (or SIGTERM) ends the run; ACTIVATE_EPOCH switches the
    /// accepted controller from its tick, or from tick `k` when that has passed (or is 0: "as
    /// soon as possible"). Returns whether the epoch accepted at `k` changed.
    fn check_control(&mut self, k: u64) -> Result<bool> {
        let gate = &mut self.gate;
        let before = gate.active_epoch(k);
        let stop = self.ports.control(&mut |c| {
            if c.kind == ControlSample::ACTIVATE_EPOCH {
                // tick 0: as soon as possible, `arg` ticks from now (a swap gives the outgoing
                // controller the ticks it has already begun; a restart after a death needs
                // none).
                let from = if c.tick == 0 {
                    k + c.arg
                } else {
                    c.tick.max(k)
                };
                gate.schedule_switch(c.epoch, from);
            }
        })?;
        if stop || self.ports.terminated() {
            return Err(crate::args::Stopped(k).into());
        }
        Ok(self.gate.active_epoch(k) != before)
    }

    /// Lockstep: waits before tick `k` while it is [`RECORDER_LEAD`] ticks or more ahead of
    /// the recorder's drain mark. Realtime never waits for the recorder (a slow one loses
    /// samples and counts them); lockstep has no clock to keep, so it keeps every sample.
    fn keep_behind_recorder(&mut self, k: u64) -> Result<()> {
        if k < self.recorded + RECORDER_LEAD {
            return Ok(());
        }
        if let Some(r) = self.ports.recorder_progress()? {
            self.recorded = self.recorded.max(r);
        }
        if k >= self.recorded + RECORDER_LEAD {
            self.recorder_waits += 1;
        }
        while k >= self.recorded + RECORDER_LEAD {
            let until = self.clock.now_ns() + LOCKSTEP_SLICE_NS;
            match self.ports.wait_recorder(until)? {
                Some(r) => self.recorded = self.recorded.max(r),
                None => {
                    // Alive, and still obeying STOP while the supervisor is slow.
                    self.ports.heartbeat()?;
                    self.check_control(k)?;
                }
            }
        }
        Ok(())
    }

    /// Lockstep: waits for `cmd_k` of the active epoch however long it takes, spinning
    /// briefly first. While it waits it watches run control, so a restarted controller can be
    /// activated for this very tick (then `state_k` is published again, naming the new
    /// epoch). Gives up after the watchdog's silence.
    fn wait_lockstep(&mut self, state: &mut StateSample) -> Result<Option<IncomingCommand>> {
        let k = state.k;
        let t_state = state.t_publish_ns;
        let watchdog_ns = self.opts.watchdog_ns;
        let spin_until = t_state + self.opts.spin_ns.min(LOCKSTEP_SPIN_NS);
        let mut give_up = t_state + watchdog_ns;
        loop {
            let slice_end = give_up.min(self.clock.now_ns() + LOCKSTEP_SLICE_NS);
            match self.ports.recv_command(spin_until, slice_end)? {
                Some(c) => {
                    let c = command_from_wire(&c);
                    if self.gate.is_for(k, &c) {
                        return Ok(Some(c));
                    }
                }
                None => {
                    // Waiting on the controller, alive: the supervisor tells a hung controller
                    // from a stopped plant by these.
                    self.ports.heartbeat()?;
                    if self.check_control(k)? {
                        // A restarted controller resumes from the applied command: hand it
                        // the newest one (the publisher's history) before its first state.
                        self.ports.refresh_applied()?;
                        state.active_epoch = self.gate.active_epoch(k);
                        state.t_publish_ns = self.clock.now_ns();
                        self.ports.publish_state(*state, true)?;
                        give_up = state.t_publish_ns + watchdog_ns;
                    }
                    if self.clock.now_ns() >= give_up {
                        bail!(
                            "watchdog: no command for tick {k} within {:.1} s; the controller is gone",
                            watchdog_ns as f64 / 1e9
                        );
                    }
                }
            }
        }
    }

    /// Realtime: busy-polls for `cmd_k` for `spin_ns` (it normally arrives within tens of
    /// µs) unless `spin` is off, then sleeps on the event until the command deadline;
    /// `None`: it passed.
    fn wait_realtime(
        &mut self,
        k: u64,
        schedule: &TickSchedule,
        t_state: u64,
        spin: bool,
    ) -> Result<Option<IncomingCommand>> {
        let deadline = schedule.command_deadline_ns(k);
        let spin_ns = if spin { self.opts.spin_ns } else { 0 };
        let spin_until = (t_state + spin_ns).min(deadline);
        let mut dropped: Option<(u64, u32)> = None;
        while let Some(c) = self.ports.recv_command(spin_until, deadline)? {
            let c = command_from_wire(&c);
            if self.gate.is_for(k, &c) {
                return Ok(Some(c));
            }
            dropped = Some((c.k, c.epoch));
        }
        tracing::debug!(
            tick = k,
            epoch = self.gate.active_epoch(k),
            "deadline miss; last command seen (tick, epoch): {dropped:?}"
        );
        Ok(None)
    }
}
