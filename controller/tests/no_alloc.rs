//! Nothing in the tick path allocates: a counting global allocator watches thousands of PID and
//! Fuzzy-PID steps (and a hand-over) and must see zero allocations.

use asv_controller::{ControlInput, Controller, ControllerKind, PaperController, Predecessor};
use asv_testkit::{allocations, paper};

#[global_allocator]
static GLOBAL: asv_testkit::CountingAllocator = asv_testkit::CountingAllocator;

#[test]
fn controller_steps_do_not_allocate() {
    let config = paper::controller_config();
    let mut pid = PaperController::new(ControllerKind::Pid, &config);
    let mut fuzzy = PaperController::new(ControllerKind::FuzzyPid, &config);
    let before = allocations();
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
    let after = allocations();
    assert!(sum.is_finite());
    assert_eq!(after - before, 0, "allocations in the tick path");
}
