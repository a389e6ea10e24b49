//! The plant loop driven without processes or sleeping: a fake of its ports that answers
//! like a controller, and the [`ManualClock`].

use anyhow::Result;
use asv_ipc::samples::{AppliedSample, CommandSample, ControlSample, ControllerName, StateSample};
use asv_plant::Plant;

use super::*;
use crate::plant::tick_loop::RECORDER_LEAD;
use crate::scenario::Failsafe;
use crate::tick::{Clock, ManualClock};

const DT: f64 = 0.01;
const T0: u64 = 1_000_000_000;

/// A scripted controller: the command it sends for a state, if any.
type Answer<'c> = Box<dyn FnMut(&StateSample) -> Option<CommandSample> + 'c>;

/// Answers each published state with `answer(state)` (a controller), one command per state.
struct FakePorts<'c> {
    clock: &'c ManualClock,
    answer: Answer<'c>,
    pending: Option<CommandSample>,
    control: Vec<ControlSample>,
    states: Vec<StateSample>,
    applied: Vec<AppliedSample>,
    heartbeats: u32,
    /// A recorder that drains only when waited for, after this many silent slices; `None`:
    /// one that keeps up with every tick.
    slow_recorder: Option<u32>,
    silent: u32,
    /// Ticks published beyond the recorder's last mark, at each wait for it.
    lead_at_wait: Vec<u64>,
    recorded: u64,
    /// How long each wait for a command may spin: `spin_until − now` when it began.
    spins: Vec<u64>,
}

impl<'c> FakePorts<'c> {
    fn new(
        clock: &'c ManualClock,
        answer: impl FnMut(&StateSample) -> Option<CommandSample> + 'c,
    ) -> Self {
        Self {
            clock,
            answer: Box::new(answer),
            pending: None,
            control: Vec::new(),
            states: Vec::new(),
            applied: Vec::new(),
            heartbeats: 0,
            slow_recorder: None,
            silent: 0,
            lead_at_wait: Vec::new(),
            recorded: 0,
            spins: Vec::new(),
        }
    }
}

impl PlantPorts for FakePorts<'_> {
    fn wait_for_start(&mut self) -> Result<u64> {
        Ok(T0)
    }
    fn publish_state(&mut self, state: StateSample, wake: bool) -> Result<()> {
        self.states.push(state);
        if wake {
            self.pending = (self.answer)(&state);
        }
        Ok(())
    }
    fn publish_applied(&mut self, applied: AppliedSample) -> Result<()> {
        self.applied.push(applied);
        Ok(())
    }
    fn refresh_applied(&mut self) -> Result<()> {
        Ok(())
    }
    fn recv_command(&mut self, spin_until_ns: u64, until_ns: u64) -> Result<Option<CommandSample>> {
        self.spins
            .push(spin_until_ns.saturating_sub(self.clock.now_ns()));
        match self.pending.take() {
            Some(c) => Ok(Some(c)),
            None => {
                // Nothing comes: the wait lasts until its end.
                self.clock.sleep_until_ns(until_ns);
                Ok(None)
            }
        }
    }
    fn recorder_progress(&mut self) -> Result<Option<u64>> {
        Ok(match self.slow_recorder {
            None => Some(self.applied.len() as u64),
            Some(_) => None,
        })
    }
    fn wait_recorder(&mut self, until_ns: u64) -> Result<Option<u64>> {
        let silent_slices = self.slow_recorder.unwrap_or(0);
        if self.silent == 0 {
            self.lead_at_wait
                .push(self.states.len() as u64 - self.recorded);
        }
        if self.silent < silent_slices {
            self.silent += 1;
            self.clock.sleep_until_ns(until_ns);
            return Ok(None);
        }
        self.silent = 0;
        self.recorded = self.applied.len() as u64;
        Ok(Some(self.recorded))
    }
    fn heartbeat(&mut self) -> Result<()> {
        self.heartbeats += 1;
        Ok(())
    }
    fn control(&mut self, other: &mut dyn FnMut(&ControlSample)) -> Result<bool> {
        self.control.drain(..).for_each(|c| other(&c));
        Ok(false)
    }
    fn terminated(&self) -> bool {
        false
    }
}

/// The shipped circle's vessel, at its initial state.
fn plant() -> Plant {
    let text = include_str!("../../../config/circular.toml");
    crate::scenario::Scenario::parse(std::path::Path::new("circular.toml"), text)
        .expect("the shipped scenario is valid")
        .plant()
}

fn command(k: u64, epoch: u32, tau: [f64; 3]) -> CommandSample {
    CommandSample {
        k,
        epoch,
        name: ControllerName::new("pid").expect("fits"),
        tau,
        ..Default::default()
    }
}

fn options(ticks: u64, lockstep: bool) -> PlantLoopOptions {
    PlantLoopOptions {
        ticks,
        dt: DT,
        command_deadline: 0.8,
        lockstep,
        wake_early_ns: 200_000,
        spin_ns: 1_000_000,
        watchdog_ns: 5_000_000_000,
    }
}

fn gate() -> CommandGate {
    CommandGate::new([20.0, 20.0, 5.0], Failsafe::Hold, 1)
}

/// Lockstep: every tick's command is applied, the vessel moves exactly as the plant library
/// steps it, and the final state closes the run.
#[test]
fn lockstep_applies_every_command_and_integrates_like_the_library() {
    let clock = ManualClock::at(T0);
    let tau = |k: u64| [1.0 + k as f64 * 0.01, -0.5, 0.1];
    let ports = FakePorts::new(&clock, |s| Some(command(s.k, 1, tau(s.k))));
    let mut l = PlantLoop::new(plant(), gate(), ports, &clock, options(50, true));
    l.run().expect("runs");
    let p = l.ports();
    assert_eq!(p.applied.len(), 50);
    assert!(p
        .applied
        .iter()
        .all(|a| a.status == AppliedSample::STATUS_APPLIED));
    let mut reference = plant();
    for k in 0..50 {
        assert_eq!(p.applied[k as usize].tau, tau(k));
        assert_eq!(
            p.states[k as usize].eta,
            <[f64; 3]>::from(reference.state().eta)
        );
        reference.step(tau(k));
    }
    let last = p.states.last().expect("the final state");
    assert!(last.is_final());
    assert_eq!((last.k, last.eta), (50, reference.state().eta.into()));
    assert_eq!(
        l.recorder_waits(),
        0,
        "a recorder that keeps up is never waited for"
    );
}

/// Lockstep: a recorder that falls behind holds the plant back (back-pressure) instead of
/// losing samples; the plant stays within [`RECORDER_LEAD`] ticks of it, heartbeats while it
/// waits, and still runs every tick.
#[test]
fn lockstep_waits_for_a_recorder_that_falls_behind() {
    let clock = ManualClock::at(T0);
    let mut ports = FakePorts::new(&clock, |s| Some(command(s.k, 1, [0.5; 3])));
    ports.slow_recorder = Some(2);
    let ticks = 4 * RECORDER_LEAD + 100;
    let mut l = PlantLoop::new(plant(), gate(), ports, &clock, options(ticks, true));
    l.run().expect("runs");
    let p = l.ports();
    assert_eq!(p.applied.len() as u64, ticks);
    assert_eq!(l.recorder_waits(), 4);
    assert_eq!(p.lead_at_wait, vec![RECORDER_LEAD; 4]);
    assert_eq!(p.heartbeats, 4 * 2, "two silent slices per wait");
}

/// Realtime: a command that does not come by the deadline is a deadline miss and the last
/// accepted one is held; one from another epoch is dropped; a non-finite one is rejected.
#[test]
fn realtime_holds_the_last_command_on_a_miss_and_rejects_bad_ones() {
    let clock = ManualClock::at(T0);
    let ports = FakePorts::new(&clock, |s| match s.k {
        3 => None,
        4 => Some(command(4, 7, [9.0; 3])),
        5 => Some(command(5, 1, [f64::NAN; 3])),
        k => Some(command(k, 1, [k as f64 * 0.1; 3])),
    });
    let mut l = PlantLoop::new(plant(), gate(), ports, &clock, options(8, false));
    l.run().expect("runs");
    let status: Vec<u32> = l.ports().applied.iter().map(|a| a.status).collect();
    let (ok, miss, rej) = (
        AppliedSample::STATUS_APPLIED,
        AppliedSample::STATUS_FAILSAFE_DEADLINE_MISS,
        AppliedSample::STATUS_FAILSAFE_REJECTED,
    );
    assert_eq!(status, vec![ok, ok, ok, miss, miss, rej, ok, ok]);
    let held = [0.2; 3];
    for k in 3..6 {
        let a = &l.ports().applied[k];
        assert_eq!((a.tau, a.source_k), (held, 2), "tick {k} holds cmd_2");
    }
    assert_eq!((l.gate().deadline_misses(), l.gate().rejected()), (2, 1));
}

/// A tick whose command deadline had passed when the plant woke is skipped under the
/// failsafe, its state published for the record only (no controller is woken for it).
#[test]
fn realtime_skips_a_tick_it_woke_too_late_for() {
    let clock = ManualClock::at(T0);
    let mut woken = Vec::new();
    let ports = FakePorts::new(&clock, |s| {
        woken.push(s.k);
        if s.k == 2 {
            // The controller answers, then the host stalls the plant for 35 ms: past the deadlines of ticks 3 and 4.
            clock.advance(35_000_000);
        }
        Some(command(s.k, 1, [0.5; 3]))
    });
    let mut l = PlantLoop::new(plant(), gate(), ports, &clock, options(8, false));
    l.run().expect("runs");
    let p = l.ports();
    let skipped: Vec<u64> = p
        .applied
        .iter()
        .filter(|a| a.status == AppliedSample::STATUS_SKIPPED)
        .map(|a| a.k)
        .collect();
    assert_eq!(skipped, vec![3, 4]);
    assert!(p.states[3].is_skipped() && p.states[4].is_skipped());
    drop(l);
    assert_eq!(
        woken,
        vec![0, 1, 2, 5, 6, 7, 8],
        "no controller is woken for a skipped tick"
    );
}

/// Run control switches the accepted epoch: from then on the states name it and only its
/// commands are applied.
#[test]
fn an_activated_epoch_is_named_in_the_states_and_accepted() {
    let clock = ManualClock::at(T0);
    let mut ports = FakePorts::new(&clock, |s| {
        Some(command(s.k, s.active_epoch, [f64::from(s.active_epoch); 3]))
    });
    ports.control.push(ControlSample::activate_epoch(2, 4));
    let mut l = PlantLoop::new(plant(), gate(), ports, &clock, options(8, true));
    l.run().expect("runs");
    let p = l.ports();
    let epochs: Vec<u32> = p.states.iter().take(8).map(|s| s.active_epoch).collect();
    assert_eq!(epochs, vec![1, 1, 1, 1, 2, 2, 2, 2]);
    assert!(p.applied[4..]
        .iter()
        .all(|a| a.epoch == 2 && a.tau == [2.0; 3]));
}

/// Realtime on a host that preempts spinners (every spin costs 1 ms of run delay): the plant
/// stops spinning, before the tick and for the command, for 2, 4, 8, … ticks after each
/// contended one; every tick still runs and applies its command. On a quiet host it spins
/// every tick.
#[test]
fn realtime_stops_spinning_while_the_spins_are_preempted() {
    let run = |delay_per_spin: u64| {
        let clock = ManualClock::at(T0);
        clock.set_spin_run_delay(delay_per_spin);
        let ports = FakePorts::new(&clock, |s| Some(command(s.k, 1, [0.5; 3])));
        let mut l = PlantLoop::new(plant(), gate(), ports, &clock, options(100, false));
        l.run().expect("runs");
        let spun: Vec<u64> = (0..100u64)
            .filter(|&k| l.ports().spins[k as usize] > 0)
            .collect();
        let applied = l
            .ports()
            .applied
            .iter()
            .filter(|a| a.status == AppliedSample::STATUS_APPLIED)
            .count();
        (spun, applied, l.spins().clone())
    };
    let (spun, applied, g) = run(1_000_000);
    // Tick 0 starts at once (nothing to spin for before it): the first contended tick is 1.
    assert_eq!(spun, vec![0, 1, 4, 9, 18, 35, 68]);
    assert_eq!(applied, 100);
    assert_eq!((g.contended_ticks(), g.held_ticks()), (6, 93));

    let (spun, applied, g) = run(0);
    assert_eq!(spun.len(), 100);
    assert_eq!(applied, 100);
    assert_eq!((g.contended_ticks(), g.held_ticks()), (0, 0));
}
