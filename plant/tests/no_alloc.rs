//! The plant's step does not allocate (it runs in the tick path of the plant process).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use asv_plant::{
    AddedMass, Damping, DisturbanceSpec, Plant, PlantOptions, VesselModel, VesselParams,
    VesselState,
};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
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
fn plant_steps_do_not_allocate() {
    let params = VesselParams {
        m: 10.0,
        iz: 1.76,
        xg: 0.046,
        added_mass: AddedMass {
            x_udot: -2.0,
            y_vdot: -10.0,
            y_rdot: 0.0,
            n_vdot: 0.0,
            n_rdot: -1.0,
        },
        damping: Damping {
            x_u: -0.72253,
            y_v: -0.88965,
            y_r: -7.25,
            n_v: 0.3130,
            n_r: -1.9,
            x_uu: -1.32742,
            y_vv: -36.47287,
            y_rv: -0.845,
            y_vr: -0.805,
            y_rr: -3.45,
            n_vv: -3.95645,
            n_rv: -0.08,
            n_vr: 0.13,
            n_rr: -0.75,
        },
    };
    let model = VesselModel::new(params).expect("paper parameters are physical");
    let mut plant = Plant::new(
        model,
        VesselState::default(),
        DisturbanceSpec::GaussMarkov {
            time_constant: [5.0; 3],
            sigma: [0.5; 3],
            mean: [0.0; 3],
            seed: 3,
        },
        PlantOptions {
            dt: 0.01,
            substeps: 2,
        },
    );
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    for k in 0..5000 {
        let t = k as f64 * 0.01;
        plant.step([t.sin(), 0.5 * t.cos(), 0.1]);
    }
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    assert!(plant.state().is_finite());
    assert_eq!(after - before, 0, "allocations in the plant step");
}
