//! The computed-torque law on the paper's vessel (Fossen's textbook form):
//!
//! `η̇ = R(ψ)ν`, `M ν̇ + C(ν)ν + D(ν)ν = τ`. With `e = η_d − η` (heading wrapped) and
//! `ė = η̇_d − R(ψ)ν`, the desired earth-frame acceleration is
//! `a = η̈_d + K_d ė + K_p e + K_i ∫e`; in the body frame `ν̇* = Rᵀ(ψ)(a − Ṙν) = Rᵀa − S(r)ν`;
//! the command is `τ = M ν̇* + C(ν)ν + D(ν)ν`, clamped per axis to `±τ_max`. Unsaturated and in
//! calm water the vessel then accelerates exactly as `ν̇*` and every axis obeys
//! `ë + K_d ė + K_p e + K_i ∫e = 0`.

use asv_controller::{
    layout_id, tracking_error, Command, ControlInput, Controller, Freezable, Handover,
    HandoverError, HandoverReader, HandoverWriter, AXES,
};
use asv_plant::{rotation, VesselModel};
use nalgebra::{Matrix3, Vector3};

use crate::settings::Settings;

/// The name in `log.csv`'s `controller` column.
pub const NAME: &str = "feedback-linearization";

/// The law and its state.
#[derive(Debug, Clone, PartialEq)]
pub struct FeedbackLinearization {
    model: VesselModel,
    tau_max: [f64; 3],
    settings: Settings,
    state: FlState,
    /// The newest command the plant applied, while waiting to take over after a failure: its
    /// tick, and its state if it was this law's (from [`Controller::seed`]).
    seeded: Option<(u64, Option<FlState>)>,
}

/// What the law hands over, to a successor of the same law or to its own restarted
/// instance: the integral of the error and the decaying bumpless offset.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FlState {
    /// `∫e dt` per axis, earth frame (m·s, m·s, rad·s).
    pub integral: [f64; 3],
    /// Bumpless offset on the body-frame command (N, N, N·m), decaying.
    pub bias: [f64; 3],
}

/// Layout `fbl ` v1: the integral, then the offset, 6 `f64`s (48 bytes).
impl Freezable for FlState {
    const LAYOUT: u32 = layout_id(b"fbl ");
    const VERSION: u32 = 1;

    fn freeze(&self, w: &mut HandoverWriter) -> Result<(), HandoverError> {
        w.put_f64s(&self.integral)?;
        w.put_f64s(&self.bias)
    }

    fn thaw(r: &mut HandoverReader<'_>) -> Result<Self, HandoverError> {
        Ok(Self {
            integral: r.f64x3()?,
            bias: r.f64x3()?,
        })
    }
}

/// What the law asks of the vessel at one tick, before the bumpless offset and saturation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Demand {
    /// Commanded body acceleration `ν̇*` (m/s², m/s², rad/s²).
    pub nu_dot: [f64; 3],
    /// The force that produces it, `M ν̇* + C(ν)ν + D(ν)ν` (N, N, N·m).
    pub tau: [f64; 3],
    /// Tracking error `e = η_d − η` (heading wrapped).
    pub error: [f64; 3],
    /// Its rate `ė = η̇_d − R(ψ)ν`.
    pub error_rate: [f64; 3],
}

/// `S(r)`, the skew-symmetric matrix of `Ṙ(ψ) = R(ψ) S(r)`.
fn skew(r: f64) -> Matrix3<f64> {
    Matrix3::new(0.0, -r, 0.0, r, 0.0, 0.0, 0.0, 0.0, 0.0)
}

impl FeedbackLinearization {
    /// A law at rest for the vessel `model` (the plant crate's own, from the scenario) with
    /// actuator limits `tau_max` (the scenario's `controller.tau_max`).
    pub fn new(model: VesselModel, tau_max: [f64; 3], settings: Settings) -> Self {
        Self {
            model,
            tau_max,
            settings,
            state: FlState::default(),
            seeded: None,
        }
    }

    /// Its state after the last step.
    pub fn state(&self) -> &FlState {
        &self.state
    }

    /// Its settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The force that gives the vessel body acceleration `nu_dot` at velocity `nu` in calm
    /// water: the inverse of [`VesselModel::nu_dot`].
    pub fn inverse_dynamics(&self, nu: &[f64; 3], nu_dot: &[f64; 3]) -> [f64; 3] {
        let nu = Vector3::from(*nu);
        let m = self.model.mass();
        let tau = m * Vector3::from(*nu_dot)
            + self.model.coriolis(&nu) * nu
            + self.model.damping(&nu) * nu;
        tau.into()
    }

    /// The law's demand for `input` with the integral accumulated up to the previous tick.
    pub fn demand(&self, input: &ControlInput) -> Demand {
        let g = &self.settings.gains;
        let psi = input.eta[2];
        let nu = Vector3::from(input.nu);
        let r = rotation(psi);
        let eta_dot = r * nu;
        let e = tracking_error(&input.eta_ref, &input.eta);
        let mut de = [0.0; 3];
        let mut a = Vector3::zeros();
        for i in AXES {
            de[i] = input.eta_ref_dot[i] - eta_dot[i];
            a[i] = input.eta_ref_ddot[i]
                + g.kd[i] * de[i]
                + g.kp[i] * e[i]
                + g.ki[i] * self.state.integral[i];
        }
        let nu_dot: [f64; 3] = (r.transpose() * a - skew(nu[2]) * nu).into();
        Demand {
            nu_dot,
            tau: self.inverse_dynamics(&input.nu, &nu_dot),
            error: e,
            error_rate: de,
        }
    }
}

impl Controller for FeedbackLinearization {
    fn name(&self) -> &str {
        NAME
    }

    /// `τ_k = sat(τ_law + b)`; then the offset `b` decays by `exp(−dt/T_b)`. The integral
    /// grows only while no axis is clamped (anti-windup), so a long saturation (the heading
    /// transient at the start of the lemniscate) does not wind it up.
    fn step(&mut self, input: &ControlInput) -> Command {
        let d = self.demand(input);
        let s = &mut self.state;
        let mut tau = [0.0; 3];
        let mut clamped = false;
        for i in AXES {
            let u = d.tau[i] + s.bias[i];
            tau[i] = u.clamp(-self.tau_max[i], self.tau_max[i]);
            clamped |= tau[i] != u;
        }
        if !clamped {
            for i in AXES {
                s.integral[i] += d.error[i] * input.dt;
            }
        }
        let decay = (-input.dt / self.settings.bumpless_time_constant).exp();
        for b in &mut s.bias {
            *b *= decay;
        }
        Command {
            tau,
            gains: self.settings.gains,
            error: d.error,
            error_rate: d.error_rate,
        }
    }

    fn handover(&self) -> Handover {
        Handover::freeze(&self.state).unwrap_or_default()
    }

    /// A block of another law (or another version of this one) is refused.
    fn restore(&mut self, handover: &Handover) -> bool {
        let state = handover.thaw::<FlState>();
        if let Ok(s) = state {
            self.state = s;
        }
        state.is_ok()
    }

    /// Follows the newest command the plant applied: its tick, and its state when it was this
    /// law's (the failed instance's), so that a restart continues its integral; a newer
    /// command of another law forgets it.
    fn seed(&mut self, k: u64, handover: &Handover) {
        if self.seeded.is_none_or(|(j, _)| j < k) {
            self.seeded = Some((k, handover.thaw::<FlState>().ok()));
        }
    }

    // `take_over` is the trait's: from another instance of this law its state is restored
    // (the law needs nothing else to continue exactly); from any other law (PID, Fuzzy-PID)
    // it starts at that law's last command through `resume`.

    /// After this law's own failure the integral continues from the failed instance's last
    /// applied state ([`Controller::seed`]); a foreign predecessor's is not taken over (its
    /// units and anti-windup are not this law's), so the integral starts at zero. The whole
    /// difference between `tau_applied` and the law's own command becomes the decaying
    /// offset, so the first command is `tau_applied`.
    fn resume(&mut self, input: &ControlInput, tau_applied: &[f64; 3]) {
        let integral = match self.seeded {
            Some((j, Some(s))) if j < input.k => s.integral,
            _ => [0.0; 3],
        };
        self.state = FlState {
            integral,
            bias: [0.0; 3],
        };
        let d = self.demand(input);
        for i in AXES {
            self.state.bias[i] = tau_applied[i] - d.tau[i];
        }
    }
}
