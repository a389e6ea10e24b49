//! One plant tick: RK4 over the 3-DoF model, calm water and Gauss–Markov disturbance.

use asv_plant::{
    AddedMass, Damping, DisturbanceSpec, Plant, PlantOptions, VesselModel, VesselParams,
    VesselState,
};
use criterion::{black_box, criterion_group, criterion_main, Criterion};

fn paper_model() -> VesselModel {
    VesselModel::new(VesselParams {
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
    })
    .expect("paper parameters are physical")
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
