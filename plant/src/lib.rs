//! The paper's autonomous surface vessel as a pure plant: the 3-DoF Fossen model (SPEC §1), an
//! RK4 integrator with zero-order hold on the command, and the environmental disturbance.
//!
//! No I/O, no clock: the in-process simulation and the `asv-plant` process call the same
//! [`Plant::step`], which is what makes their logs byte-identical.

pub mod disturbance;
pub mod model;
pub mod verdict;

pub use disturbance::{
    jonswap, Disturbance, DisturbanceSpec, DEFAULT_GAMMA, DEFAULT_WAVE_COMPONENTS,
    MAX_WAVE_COMPONENTS,
};
pub use model::{rotation, AddedMass, Damping, ModelError, VesselModel, VesselParams, VesselState};
pub use verdict::Verdict;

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
