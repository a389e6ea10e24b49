//! Nothing in the tick path allocates: a counting global allocator watches thousands of steps,
//! take-overs (from the PID and from itself), restores and resumes, and must see none.

mod support;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use asv_controller::{Controller, ControllerKind, Predecessor};
use asv_fl_controller::NAME;
use support::{Case, CIRCULAR};

struct Counting;

thread_local! {
    /// Allocations of this thread only (the harness's own threads allocate as they like).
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
fn the_law_does_not_allocate_per_tick() {
    let case = Case::parse(CIRCULAR);
    let table = case.table;
    let mut fl = case.law(&table);
    let mut other = case.law(&table);
    let mut pid = case.scenario.controller(ControllerKind::Pid);
    let mut plant = case.scenario.plant();
    let before = ALLOCATIONS.with(Cell::get);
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
    let after = ALLOCATIONS.with(Cell::get);
    assert!(sum.is_finite());
    assert_eq!(after - before, 0, "allocations in the tick path");
}
