//! The law through the controller runtime a process runs (`asv_node::testing`), without
//! processes: it takes the loop over from the paper's PID and hands it back without a bump,
//! and after a crash its restart resumes from the command the plant held, to the bit.

mod support;

use asv_controller::ControllerKind;
use asv_fl_controller::FlState;
use asv_node::testing::{self, HarnessOptions, Lifecycle, TickOutcome, Verdict};
use support::{Case, CIRCULAR};

fn jump(a: &TickOutcome, b: &TickOutcome) -> f64 {
    (0..3)
        .map(|i| (b.tau[i] - a.tau[i]).abs())
        .fold(0.0, f64::max)
}

fn run(case: &Case, lifecycle: Lifecycle) -> Vec<TickOutcome> {
    run_whole(case, lifecycle).ticks
}

fn run_whole(case: &Case, lifecycle: Lifecycle) -> testing::HarnessRun {
    let mut table = case.table;
    table.ki = [0.5, 0.5, 0.5]; // integral action: state that must travel
    let options = HarnessOptions {
        ticks: Some(1500),
        lifecycle,
        ..HarnessOptions::default()
    };
    let run = testing::run(&case.scenario, &options, || case.law(&table)).expect("a run");
    assert_eq!(run.ticks.len(), 1500, "{lifecycle:?}");
    assert!(run.ticks.iter().all(|t| t.verdict == Verdict::Applied));
    run
}

#[test]
fn it_takes_the_loop_from_the_pid_and_hands_it_back_without_a_bump() {
    let case = Case::parse(CIRCULAR);
    for lifecycle in [
        Lifecycle::SwapIn {
            from: ControllerKind::Pid,
            at: 1000,
        },
        Lifecycle::SwapOut {
            to: ControllerKind::Pid,
            at: 1000,
        },
    ] {
        let t = run(&case, lifecycle);
        let before = t[900..1000]
            .windows(2)
            .map(|w| jump(&w[0], &w[1]))
            .fold(0.0, f64::max);
        let at = jump(&t[999], &t[1000]);
        assert!(
            at <= 2.0 * before,
            "{lifecycle:?}: jump {at} against {before}"
        );
        assert_eq!((t[999].epoch, t[1000].epoch), (1, 2));
    }
}

#[test]
fn its_restart_resumes_from_the_held_command() {
    let case = Case::parse(CIRCULAR);
    let whole = run_whole(&case, Lifecycle::Restart { at: 700 });
    let t = &whole.ticks;
    assert_eq!(t[700].tau, t[699].tau, "the held command, to the bit");
    assert_eq!(t[700].epoch, 2);
    // The integral went with it: the restarted instance's first block continues the failed
    // one's last by one tick's `e·dt`, far from the zero a restart without state starts at.
    let state = |epoch: u32, k: u64| -> FlState {
        let c = whole
            .commands
            .iter()
            .find(|c| (c.epoch, c.k) == (epoch, k))
            .expect("a command");
        let h = asv_node::wire::handover_from_wire(&c.handover).expect("a valid block");
        h.thaw().expect("the law's own block")
    };
    let (before, after) = (state(1, 699), state(2, 700));
    for i in 0..3 {
        let step = (t[700].error[i] * case.scenario.dt).abs();
        assert!(
            before.integral[i].abs() > 10.0 * step,
            "axis {i}: {before:?}"
        );
        assert!(
            (after.integral[i] - before.integral[i]).abs() <= step + 1e-12,
            "axis {i}: {before:?} then {after:?}"
        );
    }
}
