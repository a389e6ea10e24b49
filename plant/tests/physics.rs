//! The plant's physics on the paper's vessel (Tables 4–6, from the shipped scenario through
//! `asv_testkit::paper`, the one copy): the inertia, the Coriolis matrix, steady speed, free
//! decay, RK4's order, substeps and the disturbance's frame.

use asv_plant::{
    DisturbanceSpec, ModelError, Plant, PlantOptions, VesselModel, VesselParams, VesselState,
};
use asv_testkit::paper;
use nalgebra::Vector3;

/// The paper's Tables 4–6, signs as printed.
fn paper_params() -> VesselParams {
    *paper::vessel_model().params()
}

#[test]
fn inertia_is_symmetric_positive_definite() {
    let model = VesselModel::new(paper_params()).expect("paper parameters are physical");
    let m = model.mass();
    assert_eq!(m, &m.transpose());
    let eig = m.symmetric_eigen().eigenvalues;
    assert!(eig.iter().all(|l| *l > 0.0), "eigenvalues {eig:?}");
    assert_eq!(m[(0, 0)], 12.0);
    assert_eq!(m[(1, 1)], 20.0);
    assert!((m[(2, 2)] - 2.76).abs() < 1e-12);
}

#[test]
fn negative_mass_is_refused() {
    let mut p = paper_params();
    p.added_mass.x_udot = 20.0; // M11 = 10 − 20 < 0
    assert!(matches!(
        VesselModel::new(p),
        Err(ModelError::InertiaNotPositiveDefinite(_))
    ));
}

#[test]
fn coriolis_does_no_work() {
    let model = VesselModel::new(paper_params()).expect("paper parameters are physical");
    // A deterministic spread of velocities, including large and mixed-sign ones.
    for i in 0..200 {
        let f = i as f64;
        let nu = Vector3::new(
            (f * 0.37).sin() * 3.0,
            (f * 1.13).cos() * 2.0,
            (f * 0.71).sin() * 1.5,
        );
        let c = model.coriolis(&nu);
        let work = nu.dot(&(c * nu));
        assert!(work.abs() < 1e-12, "νᵀCν = {work} at {nu:?}");
        assert_eq!(c, -c.transpose(), "C must be skew-symmetric");
    }
}

fn plant(initial: VesselState, dt: f64) -> Plant {
    Plant::new(
        VesselModel::new(paper_params()).expect("paper parameters are physical"),
        initial,
        DisturbanceSpec::None,
        PlantOptions { dt, substeps: 1 },
    )
}

#[test]
fn constant_surge_force_reaches_the_analytic_steady_speed() {
    let d = paper_params().damping;
    let u_star = (d.x_u + (d.x_u * d.x_u - 4.0 * d.x_uu).sqrt()) / (-2.0 * d.x_uu);
    assert!((u_star - 0.637465).abs() < 1e-6, "SPEC's u* = {u_star}");
    let mut p = plant(VesselState::default(), 0.01);
    for _ in 0..20_000 {
        p.step([1.0, 0.0, 0.0]);
    }
    let s = p.state();
    assert!(
        (s.nu[0] - u_star).abs() < 1e-6,
        "u = {} vs {u_star}",
        s.nu[0]
    );
    assert!(s.nu[1].abs() < 1e-12 && s.nu[2].abs() < 1e-12);
    assert!((s.eta[0] - 200.0 * u_star).abs() < 10.0, "x = {}", s.eta[0]);
}

#[test]
fn free_decay_returns_to_rest() {
    for nu0 in [
        [1.0, 0.0, 0.0],
        [0.0, 0.5, 0.0],
        [0.0, 0.0, 0.5],
        [0.8, -0.4, 0.3],
        [-0.5, 0.3, -0.6],
    ] {
        let mut p = plant(VesselState::new([0.0; 3], nu0), 0.01);
        for _ in 0..30_000 {
            p.step([0.0; 3]);
        }
        let speed = p.state().nu.norm();
        assert!(speed < 1e-3, "from {nu0:?}: |ν| = {speed} after 300 s");
    }
}

#[test]
fn surge_at_heading_north_east() {
    let mut p = plant(
        VesselState::new([0.0, 0.0, std::f64::consts::FRAC_PI_2], [0.5, 0.0, 0.0]),
        0.01,
    );
    for _ in 0..100 {
        p.step([0.0; 3]);
    }
    let eta = p.state().eta;
    assert!(eta[1] > 0.3, "east y = {}", eta[1]);
    assert!(eta[0].abs() < 1e-12, "north x = {}", eta[0]);
}

#[test]
fn rk4_error_shrinks_sixteen_fold_when_dt_halves() {
    // A manoeuvring case exercising all couplings, in which no velocity component changes
    // sign (|u|, |v|, |r| are not smooth at zero, which would cost RK4 its order);
    // reference from a very fine step.
    let x0 = VesselState::new([0.0, 0.0, 0.3], [0.6, 0.3, 0.4]);
    let tau = [1.0, 3.0, 3.0];
    let end = 0.4;
    let run = |dt: f64| {
        let mut p = plant(x0, dt);
        let n = (end / dt).round() as usize;
        for _ in 0..n {
            let s = p.step(tau);
            assert!(
                s.nu.iter().all(|c| *c > 0.0),
                "velocity changed sign: {s:?}"
            );
        }
        *p.state()
    };
    let reference = run(0.0005);
    let err = |s: VesselState| {
        (s.eta - reference.eta)
            .norm()
            .max((s.nu - reference.nu).norm())
    };
    let e1 = err(run(0.1));
    let e2 = err(run(0.05));
    let ratio = e1 / e2;
    assert!(
        (12.0..20.0).contains(&ratio),
        "error ratio {ratio} (e(dt)={e1}, e(dt/2)={e2})"
    );
}

#[test]
fn substeps_refine_the_same_tick() {
    let x0 = VesselState::new([0.0; 3], [0.6, 0.2, 0.4]);
    let mut one = plant(x0, 0.01);
    let mut four = Plant::new(
        VesselModel::new(paper_params()).expect("paper parameters are physical"),
        x0,
        DisturbanceSpec::None,
        PlantOptions {
            dt: 0.01,
            substeps: 4,
        },
    );
    one.step([1.0, 0.0, 0.0]);
    four.step([1.0, 0.0, 0.0]);
    assert_eq!(one.tick(), four.tick());
    let diff = (one.state().nu - four.state().nu).norm();
    assert!(diff > 0.0 && diff < 1e-8, "diff {diff}");
}

#[test]
fn disturbance_is_applied_in_the_body_frame() {
    // A constant northward force on a vessel heading east pushes it to port (−sway).
    let mut p = Plant::new(
        VesselModel::new(paper_params()).expect("paper parameters are physical"),
        VesselState::new([0.0, 0.0, std::f64::consts::FRAC_PI_2], [0.0; 3]),
        DisturbanceSpec::Constant {
            value: [1.0, 0.0, 0.0],
        },
        PlantOptions {
            dt: 0.01,
            substeps: 1,
        },
    );
    for _ in 0..100 {
        p.step([0.0; 3]);
    }
    let s = p.state();
    assert!(s.nu[1] < -1e-3, "sway {}", s.nu[1]);
    assert!(s.eta[0] > 1e-3, "moves north: x = {}", s.eta[0]);
}
