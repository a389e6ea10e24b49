//! The plant's step does not allocate (it runs in the tick path of the plant process).

use asv_plant::{DisturbanceSpec, Plant, PlantOptions, VesselState};
use asv_testkit::{allocations, paper};

#[global_allocator]
static GLOBAL: asv_testkit::CountingAllocator = asv_testkit::CountingAllocator;

#[test]
fn plant_steps_do_not_allocate() {
    let mut plant = Plant::new(
        paper::vessel_model(),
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
    let before = allocations();
    for k in 0..5000 {
        let t = k as f64 * 0.01;
        plant.step([t.sin(), 0.5 * t.cos(), 0.1]);
    }
    let after = allocations();
    assert!(plant.state().is_finite());
    assert_eq!(after - before, 0, "allocations in the plant step");
}
