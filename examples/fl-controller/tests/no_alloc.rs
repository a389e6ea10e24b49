//! Nothing in the tick path allocates: a counting global allocator watches thousands of steps,
//! take-overs (from the PID and from itself), restores and resumes, and must see none.

mod support;

use asv_controller::{Controller, ControllerKind, Predecessor};
use asv_fl_controller::NAME;
use support::{Case, CIRCULAR};

#[global_allocator]
static GLOBAL: asv_testkit::CountingAllocator = asv_testkit::CountingAllocator;

#[test]
fn the_law_does_not_allocate_per_tick() {
    let case = Case::parse(CIRCULAR);
    let table = case.table;
    let mut fl = case.law(&table);
    let mut other = case.law(&table);
    let mut pid = case.scenario.controller(ControllerKind::Pid);
    let mut plant = case.scenario.plant();
    let before = asv_testkit::allocations();
    let mut sum = 0.0;
    for k in 0..3000u64 {
        let input = case.input(k, &plant);
        let pid_cmd = pid.step(&input);
        let cmd = fl.step(&input);
        sum += cmd.tau[0];
        other.take_over(
            &Predecessor {
                name: pid.name(),
                handover: pid.handover(),
                tau: pid_cmd.tau,
            },
            &input,
        );
        other.take_over(
            &Predecessor {
                name: NAME,
                handover: fl.handover(),
                tau: cmd.tau,
            },
            &input,
        );
        other.observe(&input);
        other.seed(k, &fl.handover());
        other.resume(&input, &cmd.tau);
        other.restore(&fl.handover());
        sum += other.step(&input).tau[2];
        plant.step(cmd.tau);
    }
    let after = asv_testkit::allocations();
    assert!(sum.is_finite());
    assert_eq!(after - before, 0, "allocations in the tick path");
}
