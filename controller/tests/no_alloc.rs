//! Nothing in the tick path allocates: a counting global allocator watches thousands of PID and
//! Fuzzy-PID steps (and a hand-over) and must see zero allocations.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use asv_controller::{
    ControlInput, Controller, ControllerConfig, ControllerKind, FuzzyConfig, Gains,
    PaperController, PidConfig, Predecessor, RuleBases,
};

struct Counting;

thread_local! {
    /// Allocations of this thread only: the test harness's own threads allocate whenever
    /// they like (under load, while a test measures), which must not count against it.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // `try_with`: a thread being torn down has no thread-locals left.
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn controller_steps_do_not_allocate() {
    let config = ControllerConfig {
        pid: PidConfig {
            dt: 0.01,
            tau_max: [20.0, 20.0, 5.0],
            derivative_bandwidth: 20.0,
            bumpless_time_constant: 1.0,
        },
        gains: Gains {
            kp: [100.0, 100.0, 1.0],
            ki: [0.0, 0.0, 1.0],
            kd: [100.0, 100.0, 1.0],
        },
        fuzzy: FuzzyConfig {
            error_scale: [0.5; 3],
            error_rate_scale: [0.5; 3],
            kp_scale: [50.0, 50.0, 4.0],
            ki_scale: [2.0; 3],
            kd_scale: [50.0, 50.0, 2.0],
            rules: RuleBases::default(),
        },
    };
    let mut pid = PaperController::new(ControllerKind::Pid, &config);
    let mut fuzzy = PaperController::new(ControllerKind::FuzzyPid, &config);
    let before = ALLOCATIONS.with(Cell::get);
    let mut sum = 0.0;
    for k in 0..5000u64 {
        let t = k as f64 * 0.01;
        let r = [t.sin(), t.cos(), 0.3 * t];
        let x = [0.9 * t.sin(), 1.1 * t.cos(), 0.29 * t];
        let input = ControlInput {
            k,
            dt: 0.01,
            eta: x,
            eta_ref: r,
            ..Default::default()
        };
        sum += pid.step(&input).tau[0];
        sum += fuzzy.step(&input).tau[2];
        // What a standby and a taking-over instance do per tick allocates nothing either.
        fuzzy.observe(&input);
        let previous = Predecessor {
            name: pid.name(),
            handover: pid.handover(),
            tau: [1.0; 3],
        };
        fuzzy.take_over(&previous, &input);
        fuzzy.resume(&input, &[0.5; 3]);
    }
    fuzzy.restore(&pid.handover());
    sum += fuzzy.step(&ControlInput::default()).tau[1];
    let after = ALLOCATIONS.with(Cell::get);
    assert!(sum.is_finite());
    assert_eq!(after - before, 0, "allocations in the tick path");
}
