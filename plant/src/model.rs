//! The 3-DoF Fossen model of SPEC §1, with the paper's printing errors corrected.
//!
//! Every coefficient is used with the sign printed in the paper's tables; the damping matrix is
//! `D = −(…)` (Fossen's convention), so negative hydrodynamic derivatives dissipate energy.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Hydrodynamic added-mass derivatives (paper Table 5; `N_y` there is `N_v̇`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AddedMass {
    /// `X_u̇` in kg.
    pub x_udot: f64,
    /// `Y_v̇` in kg.
    pub y_vdot: f64,
    /// `Y_ṙ` in kg·m.
    pub y_rdot: f64,
    /// `N_v̇` in kg·m.
    pub n_vdot: f64,
    /// `N_ṙ` in kg·m².
    pub n_rdot: f64,
}

/// Linear and quadratic damping derivatives (paper Table 6).
///
/// Table 6's coupled names map as `Y_rv → Y_|r|v` (`y_rv`), `Y_vr → Y_|v|r` (`y_vr`),
/// `N_rv → N_|r|v` (`n_rv`), `N_vr → N_|v|r` (`n_vr`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Damping {
    /// `X_u`, linear surge damping, N·s/m.
    pub x_u: f64,
    /// `Y_v`, linear sway damping, N·s/m.
    pub y_v: f64,
    /// `Y_r`, sway force from yaw rate, N·s.
    pub y_r: f64,
    /// `N_v`, yaw moment from sway, N·s.
    pub n_v: f64,
    /// `N_r`, linear yaw damping, N·m·s.
    pub n_r: f64,
    /// `X_|u|u`, quadratic surge damping.
    pub x_uu: f64,
    /// `Y_|v|v`, quadratic sway damping.
    pub y_vv: f64,
    /// `Y_|r|v`, sway force from `|r|·v`.
    pub y_rv: f64,
    /// `Y_|v|r`, sway force from `|v|·r`.
    pub y_vr: f64,
    /// `Y_|r|r`, sway force from `|r|·r`.
    pub y_rr: f64,
    /// `N_|v|v`, yaw moment from `|v|·v`.
    pub n_vv: f64,
    /// `N_|r|v`, yaw moment from `|r|·v`.
    pub n_rv: f64,
    /// `N_|v|r`, yaw moment from `|v|·r`.
    pub n_vr: f64,
    /// `N_|r|r`, quadratic yaw damping.
    pub n_rr: f64,
}

/// All vessel parameters, exactly as the scenario file carries them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VesselParams {
    /// Mass `m` in kg (Table 4).
    pub m: f64,
    /// Yaw moment of inertia `I_z` in kg·m² (Table 4).
    pub iz: f64,
    /// Longitudinal centre of gravity `x_G` in m (Table 4).
    pub xg: f64,
    /// Added mass (Table 5).
    pub added_mass: AddedMass,
    /// Damping (Table 6).
    pub damping: Damping,
}

/// Why a parameter set cannot make a physical vessel.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// The inertia matrix `M = M_RB + M_A` is not positive definite, so `ν̇` is undefined or
    /// the vessel would accelerate against the applied force.
    #[error("inertia matrix M = M_RB + M_A is not positive definite (leading minors {0:?})")]
    InertiaNotPositiveDefinite([f64; 3]),
}

/// The rotation `R(ψ)` from body to earth frame (SPEC §1).
#[inline]
pub fn rotation(psi: f64) -> Matrix3<f64> {
    let (s, c) = psi.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// The model with its constant matrices prepared once: `M`, `M⁻¹`.
#[derive(Debug, Clone, PartialEq)]
pub struct VesselModel {
    params: VesselParams,
    mass: Matrix3<f64>,
    mass_inv: Matrix3<f64>,
}

impl VesselModel {
    /// Builds the model, refusing an inertia matrix that is not positive definite.
    pub fn new(params: VesselParams) -> Result<Self, ModelError> {
        let mass = inertia_matrix(&params);
        let minors = leading_minors(&mass);
        if !minors.iter().all(|d| d.is_finite() && *d > 0.0) {
            return Err(ModelError::InertiaNotPositiveDefinite(minors));
        }
        let mass_inv = mass
            .try_inverse()
            .ok_or(ModelError::InertiaNotPositiveDefinite(minors))?;
        Ok(Self {
            params,
            mass,
            mass_inv,
        })
    }

    /// The parameters this model was built from.
    pub fn params(&self) -> &VesselParams {
        &self.params
    }

    /// `M = M_RB + M_A`, kg / kg·m / kg·m².
    pub fn mass(&self) -> &Matrix3<f64> {
        &self.mass
    }

    /// Coriolis–centripetal matrix `C(ν) = C_RB(ν) + C_A(ν)` (Fossen 2011, eq. 6.53).
    pub fn coriolis(&self, nu: &Vector3<f64>) -> Matrix3<f64> {
        let VesselParams { m, xg, .. } = self.params;
        let a = &self.params.added_mass;
        let (u, v, r) = (nu[0], nu[1], nu[2]);
        let rb13 = -m * (xg * r + v);
        let rb23 = m * u;
        let c13 = a.y_vdot * v + 0.5 * (a.y_rdot + a.n_vdot) * r;
        let c23 = -a.x_udot * u;
        let k13 = rb13 + c13;
        let k23 = rb23 + c23;
        Matrix3::new(0.0, 0.0, k13, 0.0, 0.0, k23, -k13, -k23, 0.0)
    }

    /// Damping matrix `D(ν)`, linear plus quadratic, with the minus sign of Fossen's convention.
    pub fn damping(&self, nu: &Vector3<f64>) -> Matrix3<f64> {
        let d = &self.params.damping;
        let (au, av, ar) = (nu[0].abs(), nu[1].abs(), nu[2].abs());
        let d11 = -d.x_u - d.x_uu * au;
        let d22 = -d.y_v - d.y_vv * av - d.y_rv * ar;
        let d23 = -d.y_r - d.y_vr * av - d.y_rr * ar;
        let d32 = -d.n_v - d.n_vv * av - d.n_rv * ar;
        let d33 = -d.n_r - d.n_vr * av - d.n_rr * ar;
        Matrix3::new(d11, 0.0, 0.0, 0.0, d22, d23, 0.0, d32, d33)
    }

    /// Body-frame acceleration `ν̇ = M⁻¹ (τ + τ_d − C(ν)ν − D(ν)ν)`, m/s² and rad/s².
    #[inline]
    pub fn nu_dot(&self, nu: &Vector3<f64>, tau_total: &Vector3<f64>) -> Vector3<f64> {
        let c = self.coriolis(nu);
        let d = self.damping(nu);
        self.mass_inv * (tau_total - c * nu - d * nu)
    }

    /// The full state derivative `[η̇; ν̇]` for a body-frame generalised force `τ + τ_d`.
    #[inline]
    pub fn state_dot(&self, state: &VesselState, tau_total: &Vector3<f64>) -> VesselState {
        VesselState {
            eta: rotation(state.eta[2]) * state.nu,
            nu: self.nu_dot(&state.nu, tau_total),
        }
    }
}

/// `M = M_RB + M_A`.
fn inertia_matrix(p: &VesselParams) -> Matrix3<f64> {
    let VesselParams { m, iz, xg, .. } = *p;
    let a = &p.added_mass;
    let m_rb = Matrix3::new(m, 0.0, 0.0, 0.0, m, m * xg, 0.0, m * xg, iz);
    let m_a = -Matrix3::new(
        a.x_udot, 0.0, 0.0, 0.0, a.y_vdot, a.y_rdot, 0.0, a.n_vdot, a.n_rdot,
    );
    m_rb + m_a
}

/// Leading principal minors; all positive ⇔ a symmetric matrix is positive definite
/// (Sylvester). For a non-symmetric `M` (`Y_ṙ ≠ N_v̇`) they test the symmetric part's
/// leading block only approximately, so the symmetric part is checked.
fn leading_minors(m: &Matrix3<f64>) -> [f64; 3] {
    let s = (m + m.transpose()) * 0.5;
    [
        s[(0, 0)],
        s[(0, 0)] * s[(1, 1)] - s[(0, 1)] * s[(1, 0)],
        s.determinant(),
    ]
}

/// The vessel's state `x = [η; ν]`: `η = [x, y, ψ]` (m, m, rad; NED earth frame, `ψ`
/// unwrapped), `ν = [u, v, r]` (m/s, m/s, rad/s; body frame).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VesselState {
    /// Earth-frame pose `[x, y, ψ]`.
    pub eta: Vector3<f64>,
    /// Body-frame velocity `[u, v, r]`.
    pub nu: Vector3<f64>,
}

impl VesselState {
    /// A state from plain arrays (the form scenario files and samples use).
    pub fn new(eta: [f64; 3], nu: [f64; 3]) -> Self {
        Self {
            eta: Vector3::from(eta),
            nu: Vector3::from(nu),
        }
    }

    /// `self + h·other`, used by the RK4 stages.
    #[inline]
    pub fn axpy(&self, h: f64, other: &VesselState) -> VesselState {
        VesselState {
            eta: self.eta + other.eta * h,
            nu: self.nu + other.nu * h,
        }
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.eta.iter().chain(self.nu.iter()).all(|v| v.is_finite())
    }
}
