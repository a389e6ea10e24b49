//! The harness against what it stands for: the arithmetic of the loop, the runtime's
//! hand-overs and verdicts.

use super::*;
use asv_controller::{Command, ControlInput, Handover};
use std::path::Path;

fn scenario() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/circular.toml");
    Scenario::load(&path).expect("the shipped scenario loads")
}

fn options(ticks: u64, lifecycle: Lifecycle) -> HarnessOptions {
    HarnessOptions {
        ticks: Some(ticks),
        lifecycle,
        ..HarnessOptions::default()
    }
}

fn jump(a: &TickOutcome, b: &TickOutcome) -> f64 {
    (0..3)
        .map(|i| (b.tau[i] - a.tau[i]).abs())
        .fold(0.0, f64::max)
}

fn largest_jump(t: &[TickOutcome]) -> f64 {
    t.windows(2).map(|w| jump(&w[0], &w[1])).fold(0.0, f64::max)
}

/// Alone, the runtime gives what the plant and the law give in a plain loop, to the bit.
#[test]
fn alone_the_run_is_the_plain_loop_to_the_bit() {
    let s = scenario();
    let run = run(&s, &options(500, Lifecycle::Alone), || {
        s.controller(ControllerKind::Pid)
    })
    .expect("a run");
    let mut plant = s.plant();
    let reference = s.reference();
    let mut pid = s.controller(ControllerKind::Pid);
    assert_eq!(run.ticks.len(), 500);
    for (k, t) in run.ticks.iter().enumerate() {
        let r = reference.at(s.time_of(k as u64));
        let state = *plant.state();
        let cmd = pid.step(&ControlInput {
            k: k as u64,
            dt: s.dt,
            eta: state.eta.into(),
            nu: state.nu.into(),
            eta_ref: r.eta,
            eta_ref_dot: r.eta_dot,
            eta_ref_ddot: r.eta_ddot,
        });
        assert_eq!(t.tau, cmd.tau, "tick {k}");
        assert_eq!(t.eta, <[f64; 3]>::from(state.eta), "tick {k}");
        assert_eq!((t.epoch, t.verdict), (1, Verdict::Applied));
        plant.step(cmd.tau);
    }
    assert_eq!(run.commands.len(), 500);
    assert_eq!(run.exits.len(), 1);
    assert_eq!(run.exits[0].exit, Ok(Exit::Final));
    assert_eq!(run.exits[0].law, "pid");
}

/// A swap in and a swap out: each hand-over is bumpless and the runtime says who ended how.
#[test]
fn swaps_in_and_out_are_bumpless_and_the_superseded_instance_exits() {
    let s = scenario();
    for lifecycle in [
        Lifecycle::SwapIn {
            from: ControllerKind::Pid,
            at: 300,
        },
        Lifecycle::SwapOut {
            to: ControllerKind::Pid,
            at: 300,
        },
    ] {
        let run = run(&s, &options(400, lifecycle), || {
            s.controller(ControllerKind::FuzzyPid)
        })
        .expect("a run");
        let t = &run.ticks;
        assert_eq!(t.len(), 400);
        assert!(t[..300].iter().all(|t| t.epoch == 1), "{lifecycle:?}");
        assert!(t[300..].iter().all(|t| t.epoch == 2), "{lifecycle:?}");
        assert!(t.iter().all(|t| t.verdict == Verdict::Applied));
        let before = largest_jump(&t[200..300]);
        assert!(
            jump(&t[299], &t[300]) <= 2.0 * before,
            "{lifecycle:?}: a bump"
        );
        let exits: Vec<_> = run
            .exits
            .iter()
            .map(|e| (e.epoch, e.exit.clone()))
            .collect();
        assert_eq!(
            exits,
            [
                (1, Ok(Exit::Superseded { tick: 300, by: 2 })),
                (2, Ok(Exit::Final))
            ],
            "{lifecycle:?}"
        );
    }
}

/// After a crash the restarted instance never saw its predecessor's last command: it resumes
/// from the command the plant applied, to the bit.
#[test]
fn a_restart_resumes_from_the_applied_command() {
    let s = scenario();
    let run = run(&s, &options(300, Lifecycle::Restart { at: 150 }), || {
        s.controller(ControllerKind::Pid)
    })
    .expect("a run");
    let t = &run.ticks;
    assert_eq!(t.len(), 300);
    assert_eq!(t[150].tau, t[149].tau, "the held command, to the bit");
    assert_eq!((t[149].epoch, t[150].epoch), (1, 2));
    assert_eq!(run.exits[1].exit, Ok(Exit::Final));
}

/// A stop ends the run at the runtime's next look; a late state is waited for with
/// heartbeats, and one later than the watchdog ends the instance with its error.
#[test]
fn stops_late_states_and_the_watchdog() {
    let s = scenario();
    let pid = || s.controller(ControllerKind::Pid);
    let stop = HarnessOptions {
        stop_at: Some(100),
        ..options(500, Lifecycle::Alone)
    };
    let run = run(&s, &stop, pid).expect("a run");
    assert_eq!(run.exits[0].exit, Ok(Exit::Stopped));
    assert_eq!(run.ticks.len(), 112, "the first look at or after tick 100");

    let late = HarnessOptions {
        late_states: vec![(50, 2_000_000_000)],
        ..options(100, Lifecycle::Alone)
    };
    let run_late = super::run(&s, &late, pid).expect("a run");
    assert_eq!(run_late.ticks.len(), 100);
    assert!(run_late.heartbeats >= 2, "{}", run_late.heartbeats);
    let on_time = super::run(&s, &options(100, Lifecycle::Alone), pid).expect("a run");
    assert_eq!(on_time.heartbeats, 0);
    assert_eq!(
        run_late.ticks, on_time.ticks,
        "lockstep: lateness changes nothing"
    );

    let gone = HarnessOptions {
        late_states: vec![(50, 20_000_000_000)],
        ..options(100, Lifecycle::Alone)
    };
    let run = super::run(&s, &gone, pid).expect("a run");
    assert_eq!(run.ticks.len(), 50);
    let err = run.exits[0].exit.clone().expect_err("the watchdog");
    assert!(err.contains("watchdog: no state for tick 50"), "{err}");
}

/// The PID under another name, commanding NaN at tick `nan_at`.
struct Odd {
    pid: asv_controller::PaperController,
    name: &'static str,
    nan_at: Option<u64>,
}

impl Odd {
    fn new(s: &Scenario, name: &'static str, nan_at: Option<u64>) -> Self {
        Self {
            pid: s.controller(ControllerKind::Pid),
            name,
            nan_at,
        }
    }
}

impl Controller for Odd {
    fn name(&self) -> &str {
        self.name
    }
    fn step(&mut self, input: &ControlInput) -> Command {
        let mut c = self.pid.step(input);
        if self.nan_at == Some(input.k) {
            c.tau = [f64::NAN; 3];
        }
        c
    }
    fn handover(&self) -> Handover {
        self.pid.handover()
    }
    fn restore(&mut self, handover: &Handover) -> bool {
        self.pid.restore(handover)
    }
    fn resume(&mut self, input: &ControlInput, tau: &[f64; 3]) {
        self.pid.resume(input, tau)
    }
}

/// Scripted states are given as they are, whatever is commanded; a non-finite command is
/// refused by the plant's gate as in a run.
#[test]
fn scripted_states_and_a_refused_command() {
    let s = scenario();
    let states: Vec<_> = (0..10)
        .map(|k| ([k as f64, 1.0, 0.1], [0.5, 0.0, 0.0]))
        .collect();
    let opts = HarnessOptions {
        states: States::Scripted(states.clone()),
        ..HarnessOptions::default()
    };
    let run = run(&s, &opts, || Odd::new(&s, "nan-at-5", Some(5))).expect("a run");
    assert_eq!(run.ticks.len(), 10);
    for (t, (eta, nu)) in run.ticks.iter().zip(&states) {
        assert_eq!((&t.eta, &t.nu), (eta, nu));
    }
    assert_eq!(run.ticks[5].verdict, Verdict::Rejected);
    assert_eq!(run.ticks[5].tau, run.ticks[4].tau, "held");
    assert!(run
        .ticks
        .iter()
        .filter(|t| t.k != 5)
        .all(|t| t.verdict == Verdict::Applied));
}

/// A law whose name is not a controller name, and a lifecycle tick outside the run, are
/// refused before anything runs.
#[test]
fn a_bad_name_or_tick_is_refused() {
    let s = scenario();
    let e = run(&s, &options(10, Lifecycle::Alone), || {
        Odd::new(&s, "SHOUTY", None)
    })
    .expect_err("refused");
    assert_eq!(e, HarnessError::Name("SHOUTY".into()));
    let e = run(&s, &options(10, Lifecycle::Restart { at: 10 }), || {
        s.controller(ControllerKind::Pid)
    })
    .expect_err("refused");
    assert_eq!(e, HarnessError::Tick { at: 10, ticks: 10 });
}
