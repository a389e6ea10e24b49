//! The paper's autonomous surface vessel as a pure plant: the 3-DoF Fossen model (SPEC §1), an
//! RK4 integrator with zero-order hold on the command, and the environmental disturbance.
//!
//! No I/O, no clock: the in-process simulation and the `asv-plant` process call the same
//! [`Plant::step`], which is what makes their logs byte-identical.

// Lets unit tests share tests/support/paper.rs, which names the crate as its users do.
#[cfg(test)]
extern crate self as asv_plant;
#[cfg(test)]
#[path = "../tests/support/paper.rs"]
mod paper;

pub mod disturbance;
pub mod model;

pub use disturbance::{
    jonswap, Disturbance, DisturbanceSpec, DEFAULT_GAMMA, DEFAULT_WAVE_COMPONENTS,
    MAX_WAVE_COMPONENTS,
};
pub use model::{rotation, AddedMass, Damping, ModelError, VesselModel, VesselParams, VesselState};

use nalgebra::Vector3;

/// One classical RK4 step of `dt` seconds from `x` at time `t` under the body-frame command
/// `tau` held constant over the step (zero-order hold). `tau_d(t, ψ)` gives the body-frame
/// disturbance at a stage.
#[inline]
pub fn rk4_step(
    model: &VesselModel,
    x: &VesselState,
    tau: &Vector3<f64>,
    t: f64,
    dt: f64,
    tau_d: impl Fn(f64, f64) -> Vector3<f64>,
) -> VesselState {
    let f = |t: f64, s: &VesselState| model.state_dot(s, &(tau + tau_d(t, s.eta[2])));
    let h2 = 0.5 * dt;
    let k1 = f(t, x);
    let k2 = f(t + h2, &x.axpy(h2, &k1));
    let k3 = f(t + h2, &x.axpy(h2, &k2));
    let k4 = f(t + dt, &x.axpy(dt, &k3));
    VesselState {
        eta: x.eta + (k1.eta + (k2.eta + k3.eta) * 2.0 + k4.eta) * (dt / 6.0),
        nu: x.nu + (k1.nu + (k2.nu + k3.nu) * 2.0 + k4.nu) * (dt / 6.0),
    }
}

/// Options of a plant run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantOptions {
    /// Tick period `T_s` in s (the paper's 0.01 s).
    pub dt: f64,
    /// RK4 sub-steps per tick (1 = one step per tick, the SPEC default).
    pub substeps: u32,
}

/// The vessel being simulated: model, state at tick `k`, and disturbance.
#[derive(Debug, Clone)]
pub struct Plant {
    model: VesselModel,
    state: VesselState,
    disturbance: Disturbance,
    options: PlantOptions,
    k: u64,
}

impl Plant {
    /// A plant at tick 0 in `initial` state.
    pub fn new(
        model: VesselModel,
        initial: VesselState,
        disturbance: DisturbanceSpec,
        options: PlantOptions,
    ) -> Self {
        Self {
            model,
            state: initial,
            disturbance: Disturbance::new(disturbance),
            options,
            k: 0,
        }
    }

    /// The state at the current tick `t_k`, before the tick's command acts.
    pub fn state(&self) -> &VesselState {
        &self.state
    }

    /// The current tick `k`.
    pub fn tick(&self) -> u64 {
        self.k
    }

    /// The model.
    pub fn model(&self) -> &VesselModel {
        &self.model
    }

    /// Applies `tau` (body frame, N, N, N·m) over `[t_k, t_{k+1})` and advances to `k + 1`.
    pub fn step(&mut self, tau: [f64; 3]) -> &VesselState {
        let PlantOptions { dt, substeps } = self.options;
        let substeps = substeps.max(1);
        let h = dt / f64::from(substeps);
        let t_k = self.k as f64 * dt;
        let tau = Vector3::from(tau);
        let dist = &self.disturbance;
        let t_hold = t_k;
        let tau_d = |t: f64, psi: f64| {
            // Deterministic kinds are evaluated at the stage time; Gauss–Markov is held.
            let t_eval = if dist.varies_within_tick() { t } else { t_hold };
            model::rotation(psi).transpose() * dist.omega(t_eval)
        };
        let mut x = self.state;
        for i in 0..substeps {
            x = rk4_step(&self.model, &x, &tau, t_k + f64::from(i) * h, h, tau_d);
        }
        self.state = x;
        self.disturbance.advance(dt);
        self.k += 1;
        &self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::tests::paper_params;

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
}
