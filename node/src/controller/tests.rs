//! The controller runtime driven without processes or sleeping: a scripted fake of the
//! run's ports and the [`ManualClock`].

use std::collections::VecDeque;

use anyhow::Result;
use asv_controller::{ControlInput, Controller, ControllerKind, PaperController, Predecessor};
use asv_ipc::samples::{
    AppliedSample, CommandSample, ControllerName, ReferenceSample, StateSample,
};
use asv_testkit::paper;

use super::*;
use crate::tick::{Clock, ManualClock};
use crate::wire::{command_to_wire, handover_to_wire};

/// One tick of the script: the state the plant publishes, and what the watch ports show once
/// it is out (the active instance's command and the plant's applied sample of the tick before).
struct Step {
    state: StateSample,
    commands: Vec<CommandSample>,
    applied: Vec<AppliedSample>,
}

impl Step {
    /// A state with nothing on the watch ports.
    fn only(state: StateSample) -> Self {
        Self {
            state,
            commands: vec![],
            applied: vec![],
        }
    }
}

/// The run as a script: one state per look at the state port, the references all there.
#[derive(Default)]
struct FakePorts {
    script: VecDeque<Step>,
    references: Vec<ReferenceSample>,
    references_taken: bool,
    pending_commands: Vec<CommandSample>,
    pending_applied: Vec<AppliedSample>,
    watching: bool,
    sent: Vec<CommandSample>,
    heartbeats: u32,
    stop_at_tick: Option<u64>,
    last_k: u64,
    /// Until when each wait for a state was to poll before blocking.
    spin_until: Vec<u64>,
}

impl FakePorts {
    fn next_state(&mut self) -> Option<StateSample> {
        let step = self.script.pop_front()?;
        self.pending_commands.extend(step.commands);
        self.pending_applied.extend(step.applied);
        self.last_k = step.state.k;
        Some(step.state)
    }
}

impl ControllerPorts for FakePorts {
    fn wait_for_start(&mut self) -> Result<u64> {
        Ok(1_000_000_000)
    }
    fn drain_states(&mut self, f: &mut dyn FnMut(StateSample)) -> Result<()> {
        if let Some(s) = self.next_state() {
            f(s);
        }
        Ok(())
    }
    fn recv_state(&mut self, spin_until_ns: u64, _: u64) -> Result<Option<StateSample>> {
        self.spin_until.push(spin_until_ns);
        Ok(self.next_state())
    }
    fn drain_references(&mut self, f: &mut dyn FnMut(ReferenceSample)) -> Result<()> {
        if !self.references_taken {
            self.references_taken = true;
            self.references.iter().for_each(|r| f(*r));
        }
        Ok(())
    }
    fn recv_reference(&mut self, _: u64, _: u64) -> Result<Option<ReferenceSample>> {
        Ok(None)
    }
    fn drain_watch(
        &mut self,
        commands: &mut dyn FnMut(CommandSample),
        applied: &mut dyn FnMut(AppliedSample),
    ) -> Result<()> {
        if self.watching {
            self.pending_commands.drain(..).for_each(&mut *commands);
            self.pending_applied.drain(..).for_each(&mut *applied);
        }
        Ok(())
    }
    fn watching(&self) -> bool {
        self.watching
    }
    fn stop_watching(&mut self) {
        self.watching = false;
    }
    fn send_command(&mut self, command: CommandSample) -> Result<()> {
        self.sent.push(command);
        Ok(())
    }
    fn heartbeat(&mut self) -> Result<()> {
        self.heartbeats += 1;
        Ok(())
    }
    fn stop_requested(&mut self) -> Result<bool> {
        Ok(self.stop_at_tick.is_some_and(|t| self.last_k >= t))
    }
    fn terminated(&self) -> bool {
        self.script.is_empty()
    }
}

/// A smooth tracking situation at tick `k`: the vessel a little off a moving reference.
fn tick(k: u64) -> (StateSample, ReferenceSample) {
    let t = k as f64 * 0.01;
    let state = StateSample {
        k,
        eta: [0.05 * t.sin(), 0.02 * t, 0.01 * t],
        nu: [0.1, 0.0, 0.01],
        active_epoch: 1,
        ..Default::default()
    };
    let reference = ReferenceSample {
        k,
        eta_ref: [0.1 + 0.01 * t, 0.03 * t, 0.02 * t],
        eta_ref_dot: [0.01, 0.03, 0.02],
        ..Default::default()
    };
    (state, reference)
}

fn input(k: u64) -> ControlInput {
    let (s, r) = tick(k);
    ControlInput {
        k,
        dt: 0.01,
        eta: s.eta,
        nu: s.nu,
        eta_ref: r.eta_ref,
        eta_ref_dot: r.eta_ref_dot,
        eta_ref_ddot: r.eta_ref_ddot,
    }
}

fn name(law: &impl Controller) -> ControllerName {
    ControllerName::new(law.name()).expect("a built-in name fits")
}

fn options(epoch: u32, lockstep: bool) -> InstanceOptions {
    InstanceOptions {
        epoch,
        activate_at: None,
        lockstep,
        no_spin: false,
        wake_early_ns: 1_000_000,
        wait: StateWait::Poll,
        watchdog_ns: 5_000_000_000,
        heartbeat_ns: heartbeat_ns(1.0),
        dt: 0.01,
        command_deadline: 0.5,
        #[cfg(feature = "fault-injection")]
        fault: None,
    }
}

fn final_state(k: u64) -> Step {
    Step::only(StateSample {
        k,
        flags: StateSample::FLAG_FINAL,
        ..Default::default()
    })
}

fn ports(script: Vec<Step>, ticks: u64) -> FakePorts {
    FakePorts {
        script: script.into(),
        references: (0..ticks).map(|k| tick(k).1).collect(),
        watching: true,
        ..Default::default()
    }
}

fn applied(k: u64, epoch: u32, tau: [f64; 3], source: Option<&CommandSample>) -> AppliedSample {
    AppliedSample {
        k,
        epoch,
        status: AppliedSample::STATUS_APPLIED,
        tau,
        source_k: source.map_or(AppliedSample::NO_SOURCE, |c| c.k),
        handover: source.map_or_else(Default::default, |c| c.handover),
        ..Default::default()
    }
}

/// A swap at tick 10: the standby of epoch 2 (Fuzzy-PID) shadows epoch 1 (PID), and its first
/// command continues exactly what the PID would have commanded (bumpless), then it commands
/// every tick to the end.
#[test]
fn a_standby_takes_over_at_its_tick_without_a_bump() {
    let cfg = paper::controller_config();
    let mut old = PaperController::new(ControllerKind::Pid, &cfg);
    let mut script = Vec::new();
    let mut previous: Option<CommandSample> = None;
    let mut old_next = None;
    for k in 0..20 {
        let (mut state, _) = tick(k);
        state.active_epoch = if k < 10 { 1 } else { 2 };
        script.push(Step {
            state,
            commands: previous.into_iter().collect(),
            applied: previous
                .iter()
                .map(|c| applied(c.k, 1, c.tau, Some(c)))
                .collect(),
        });
        let cmd = old.step(&input(k));
        if k < 10 {
            previous = Some(command_to_wire(k, 1, name(&old), &cmd, &old.handover(), 0));
        } else if k == 10 {
            old_next = Some(cmd.tau);
        }
    }
    script.push(final_state(20));
    let clock = ManualClock::at(0);
    let law = PaperController::new(ControllerKind::FuzzyPid, &cfg);
    let mut instance = Instance::new(
        law,
        name(&PaperController::new(ControllerKind::FuzzyPid, &cfg)),
        ports(script, 21),
        &clock,
        options(2, false),
    );
    assert_eq!(instance.run().expect("runs"), Exit::Final);
    let sent = &instance.ports().sent;
    let ticks: Vec<u64> = sent.iter().map(|c| c.k).collect();
    assert_eq!(
        ticks,
        (0..20).collect::<Vec<_>>(),
        "shadowed 0–9, commanded 10–19"
    );
    assert!(sent
        .iter()
        .all(|c| c.epoch == 2 && c.name.as_str() == Some("fuzzy-pid")));
    let first = sent[10].tau;
    let want = old_next.expect("the PID's command at the swap tick");
    for i in 0..3 {
        assert!(
            (first[i] - want[i]).abs() < 1e-9,
            "axis {i}: {first:?} vs {want:?}"
        );
    }
    // And it is what the library's own take-over gives, bit for bit.
    let mut expected = PaperController::new(ControllerKind::FuzzyPid, &cfg);
    let c9 = previous.expect("cmd_9");
    expected.take_over(
        &Predecessor {
            name: "pid",
            handover: crate::wire::handover_from_wire(&c9.handover).expect("a valid block"),
            tau: c9.tau,
        },
        &input(10),
    );
    assert_eq!(expected.step(&input(10)).tau, first);
}

/// An active instance whose state names a later epoch has been superseded: it sends nothing
/// more and exits, saying at which tick and for which epoch.
#[test]
fn a_superseded_instance_exits() {
    let cfg = paper::controller_config();
    let script: Vec<Step> = (0..8)
        .map(|k| {
            let (mut state, _) = tick(k);
            state.active_epoch = if k < 5 { 1 } else { 2 };
            Step::only(state)
        })
        .collect();
    let clock = ManualClock::at(0);
    let law = PaperController::new(ControllerKind::Pid, &cfg);
    let n = name(&law);
    let mut instance = Instance::new(law, n, ports(script, 8), &clock, options(1, true));
    assert_eq!(
        instance.run().expect("runs"),
        Exit::Superseded { tick: 5, by: 2 }
    );
    let ticks: Vec<u64> = instance.ports().sent.iter().map(|c| c.k).collect();
    assert_eq!(ticks, vec![0, 1, 2, 3, 4]);
}

/// A scheduled standby (epoch 2, at tick 6) outlives a restart of the active controller
/// before its tick (epoch 3 from tick 2): it takes over at tick 6 as scheduled, and the
/// restarted instance, once active, is superseded by it although its epoch is older.
#[test]
fn a_scheduled_standby_survives_an_earlier_restart_and_supersedes_it() {
    let cfg = paper::controller_config();
    let script = |to: u64| -> Vec<Step> {
        (0..to)
            .map(|k| {
                let (mut state, _) = tick(k);
                state.active_epoch = match k {
                    0..2 => 1,
                    2..6 => 3,
                    _ => 2,
                };
                Step::only(state)
            })
            .chain([final_state(to)])
            .collect()
    };
    let clock = ManualClock::at(0);
    let instance = |kind, opts| {
        let law = PaperController::new(kind, &cfg);
        let n = name(&law);
        Instance::new(law, n, ports(script(9), 9), &clock, opts)
    };
    let opts = InstanceOptions {
        activate_at: Some(6),
        ..options(2, true)
    };
    let mut standby = instance(ControllerKind::FuzzyPid, opts);
    assert_eq!(standby.run().expect("runs"), Exit::Final);
    let ticks: Vec<u64> = standby.ports().sent.iter().map(|c| c.k).collect();
    assert_eq!(ticks, vec![6, 7, 8], "commands from its own tick on");

    let mut restarted = instance(ControllerKind::Pid, options(3, true));
    assert_eq!(
        restarted.run().expect("runs"),
        Exit::Superseded { tick: 6, by: 2 }
    );
    let ticks: Vec<u64> = restarted.ports().sent.iter().map(|c| c.k).collect();
    assert_eq!(ticks, vec![2, 3, 4, 5]);

    // Without a schedule, a newer epoch still supersedes a standby at once.
    let mut requested = instance(ControllerKind::Pid, options(2, true));
    assert_eq!(
        requested.run().expect("runs"),
        Exit::Superseded { tick: 2, by: 3 }
    );
    assert!(requested.ports().sent.is_empty());
}

/// A restarted instance (epoch 2; epoch 1 died after tick 6) sends exactly the command the
/// plant holds until the plant has applied one of its own, then runs freely and stops
/// watching.
#[test]
fn a_restarted_instance_resumes_from_the_held_command() {
    let cfg = paper::controller_config();
    let mut old = PaperController::new(ControllerKind::Pid, &cfg);
    let mut last = None;
    for k in 0..7 {
        let cmd = old.step(&input(k));
        last = Some(command_to_wire(k, 1, name(&old), &cmd, &old.handover(), 0));
    }
    let last = last.expect("cmd_6");
    let held = last.tau;
    let mut script = Vec::new();
    for k in 7..12 {
        let (mut state, _) = tick(k);
        state.active_epoch = 2;
        // The plant holds cmd_6 over ticks 7 and 8 (deadline misses); it applies epoch 2's
        // command from tick 9 on.
        let a = if k <= 9 {
            applied(k - 1, 1, held, Some(&last))
        } else {
            applied(k - 1, 2, [0.0; 3], None)
        };
        script.push(Step {
            state,
            commands: vec![],
            applied: vec![a],
        });
    }
    script.push(final_state(12));
    let clock = ManualClock::at(0);
    let law = PaperController::new(ControllerKind::Pid, &cfg);
    let n = name(&law);
    let mut instance = Instance::new(law, n, ports(script, 13), &clock, options(2, true));
    assert_eq!(instance.run().expect("runs"), Exit::Final);
    let p = instance.ports();
    let taus: Vec<[f64; 3]> = p.sent.iter().map(|c| c.tau).collect();
    assert_eq!(
        p.sent.iter().map(|c| c.k).collect::<Vec<_>>(),
        vec![7, 8, 9, 10, 11]
    );
    assert_eq!(
        &taus[..3],
        &[held, held, held],
        "pinned to the held command"
    );
    assert_ne!(
        taus[4], held,
        "runs freely once its own command was applied"
    );
    for i in 0..3 {
        assert!(
            (taus[3][i] - held[i]).abs() < 0.5,
            "smooth after the resume: {taus:?}"
        );
    }
    assert!(!p.watching, "stops watching once it commands the loop");
    // Hand-over state travels with every command.
    assert_eq!(
        p.sent[4].handover,
        handover_to_wire(&{
            let mut probe = PaperController::new(ControllerKind::Pid, &cfg);
            probe.restore(
                &crate::wire::handover_from_wire(&p.sent[4].handover).expect("a valid block"),
            );
            probe.handover()
        })
    );
}

/// The supervisor's stop is seen at the next control check, not ignored.
#[test]
fn a_stop_ends_the_instance() {
    let cfg = paper::controller_config();
    let script: Vec<Step> = (0..40).map(|k| Step::only(tick(k).0)).collect();
    let clock = ManualClock::at(0);
    let law = PaperController::new(ControllerKind::Pid, &cfg);
    let n = name(&law);
    let mut p = ports(script, 40);
    p.stop_at_tick = Some(20);
    let mut instance = Instance::new(law, n, p, &clock, options(1, true));
    assert_eq!(instance.run().expect("runs"), Exit::Stopped);
    assert_eq!(
        instance.ports().sent.len(),
        32,
        "ticks 0–31; stopped at the check at 32"
    );
}

/// Lockstep without a peer: the watchdog ends the wait with a message naming the tick.
#[test]
fn a_missing_plant_ends_a_lockstep_instance_with_the_watchdog() {
    let cfg = paper::controller_config();
    let clock = ManualClock::at(0);
    let law = PaperController::new(ControllerKind::Pid, &cfg);
    let n = name(&law);
    let mut p = ports(vec![], 1);
    p.watching = false;
    // Nothing will come; the fake says "terminated" when the script is empty, so make time
    // run out first by a zero watchdog.
    let mut opts = options(1, true);
    opts.watchdog_ns = 0;
    let mut instance = Instance::new(law, n, p, &clock, opts);
    let e = instance.run().expect_err("no plant");
    assert!(
        e.to_string().contains("state_0") || e.to_string().contains("tick 0"),
        "{e}"
    );
}

/// A realtime PID instance that waits as `wait` for `ticks` states and the final one, run to
/// its end on `clock`.
fn run_realtime<K: Clock>(
    wait: StateWait,
    ticks: u64,
    clock: &K,
) -> Instance<'_, PaperController, FakePorts, K> {
    let mut script: Vec<Step> = (0..ticks).map(|k| Step::only(tick(k).0)).collect();
    script.push(final_state(ticks));
    let mut p = ports(script, ticks);
    p.watching = false;
    let law = PaperController::new(ControllerKind::Pid, &paper::controller_config());
    let n = name(&law);
    let opts = InstanceOptions {
        wait,
        ..options(1, false)
    };
    let mut instance = Instance::new(law, n, p, clock, opts);
    assert_eq!(instance.run().expect("runs"), Exit::Final, "{wait:?}");
    instance
}

/// Realtime: `block` never wakes early and never polls; `poll` sleeps to the early wake-up and
/// polls until half a tick; `hybrid` sleeps likewise and polls only briefly past `t_k`.
#[test]
fn each_realtime_wait_polls_as_long_as_it_says() {
    const T0: u64 = 1_000_000_000; // the fake's START
    const PERIOD: u64 = 10_000_000;
    for (wait, spin_after_t_k, sleeps) in [
        (StateWait::Block, None, false),
        (StateWait::Poll, Some(PERIOD / 2), true),
        (
            StateWait::Hybrid,
            Some(instance::HYBRID_SPIN.as_nanos() as u64),
            true,
        ),
    ] {
        let clock = ManualClock::at(0);
        let instance = run_realtime(wait, 4, &clock);
        let want: Vec<u64> = (0..5)
            .map(|k| spin_after_t_k.map_or(0, |s| T0 + k * PERIOD + s))
            .collect();
        assert_eq!(instance.ports().spin_until, want, "{wait:?}");
        // Sleeping to the early wake-up before the final state (tick 4), 1 ms ahead at first.
        let slept_to = if sleeps {
            T0 + 4 * PERIOD - 1_000_000
        } else {
            0
        };
        assert_eq!(clock.now_ns(), slept_to, "{wait:?}");
    }
}

/// A clock on which the thread is kept off the CPU for 1 ms between any two looks at its
/// run delay: every tick is contended.
struct PreemptedClock {
    inner: ManualClock,
    delay: std::cell::Cell<u64>,
}

impl Clock for PreemptedClock {
    fn now_ns(&self) -> u64 {
        self.inner.now_ns()
    }
    fn sleep_until_ns(&self, t_ns: u64) {
        self.inner.sleep_until_ns(t_ns)
    }
    fn run_delay_ns(&self) -> u64 {
        self.delay.set(self.delay.get() + 1_000_000);
        self.delay.get()
    }
}

/// Realtime `poll` on a host that preempts it: after each contended tick the controller
/// blocks instead of polling for 2, 4, 8, … ticks, and still answers every state. `block`
/// is never governed.
#[test]
fn a_polling_wait_blocks_while_its_polls_are_preempted() {
    const T0: u64 = 1_000_000_000; // the fake's START
    const PERIOD: u64 = 10_000_000;
    for (wait, polled) in [
        (StateWait::Poll, vec![0, 1, 4, 9, 18, 35]),
        (StateWait::Block, vec![]),
    ] {
        let clock = PreemptedClock {
            inner: ManualClock::at(0),
            delay: Default::default(),
        };
        let instance = run_realtime(wait, 40, &clock);
        let spins = &instance.ports().spin_until;
        let got: Vec<u64> = (0..40u64).filter(|&k| spins[k as usize] > 0).collect();
        assert_eq!(got, polled, "{wait:?}");
        for &k in &polled {
            assert_eq!(spins[k as usize], T0 + k * PERIOD + PERIOD / 2, "tick {k}");
        }
        let answered: Vec<u64> = instance.ports().sent.iter().map(|c| c.k).collect();
        assert_eq!(answered, (0..40).collect::<Vec<u64>>(), "{wait:?}");
        let g = instance.spins();
        let governed = if wait == StateWait::Poll { 5 } else { 0 };
        assert_eq!(g.contended_ticks(), governed, "{wait:?}");
    }
}
