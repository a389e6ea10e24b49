//! One plant tick: RK4 over the 3-DoF model, calm water and Gauss–Markov disturbance.

use asv_plant::{DisturbanceSpec, Plant, PlantOptions, VesselModel, VesselState};
use criterion::{black_box, criterion_group, criterion_main, Criterion};

/// The paper's vessel, as the shipped scenario holds it.
fn paper_model() -> VesselModel {
    asv_testkit::paper::vessel_model()
}

fn plant_step(c: &mut Criterion) {
    for (name, dist) in [
        ("plant_step/calm", DisturbanceSpec::None),
        (
            "plant_step/gauss_markov",
            DisturbanceSpec::GaussMarkov {
                time_constant: [5.0; 3],
                sigma: [0.5; 3],
                mean: [0.0; 3],
                seed: 1,
            },
        ),
    ] {
        let mut plant = Plant::new(
            paper_model(),
            VesselState::new([0.0; 3], [0.5, 0.1, 0.05]),
            dist,
            PlantOptions {
                dt: 0.01,
                substeps: 1,
            },
        );
        c.bench_function(name, |b| {
            b.iter(|| *plant.step(black_box([1.0, 0.2, 0.05])))
        });
    }
}

criterion_group!(benches, plant_step);
criterion_main!(benches);
