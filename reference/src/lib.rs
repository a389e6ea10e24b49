//! Reference trajectories `η_ref(t) = [x_r, y_r, ψ_r]` (SPEC §3) with analytic first and second
//! derivatives.
//!
//! The heading `ψ_r = atan2(ẏ_r, ẋ_r)` is kept continuous (unwrapped): it is the heading at
//! `t = 0` plus the integral of the analytic yaw rate, which for both paths has a closed form.
//! References are pure functions of time, so a reference process may run ahead of the loop.

use serde::{Deserialize, Serialize};
#[cfg(test)]
use std::f64::consts::TAU;
use std::f64::consts::{FRAC_PI_2, PI};

/// A reference sample at time `t`: pose, velocity and acceleration in the earth frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReferenceSample {
    /// `[x_r, y_r, ψ_r]` in m, m, rad (ψ unwrapped).
    pub eta: [f64; 3],
    /// `[ẋ_r, ẏ_r, ψ̇_r]` in m/s, m/s, rad/s.
    pub eta_dot: [f64; 3],
    /// `[ẍ_r, ÿ_r, ψ̈_r]` in m/s², m/s², rad/s².
    pub eta_ddot: [f64; 3],
}

/// The trajectories of the paper, as the scenario file names them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Trajectory {
    /// `x_r = c_x + R cos(ωt + φ₀)`, `y_r = c_y + R sin(ωt + φ₀)`.
    Circle {
        /// Centre `[c_x, c_y]` in m.
        center: [f64; 2],
        /// Radius `R` in m (> 0).
        radius: f64,
        /// Angular rate `ω` in rad/s; its sign is the direction (positive: x towards y).
        omega: f64,
        /// Phase `φ₀` in rad.
        phase: f64,
    },
    /// Lemniscate of Bernoulli, `s = ωt + φ₀`,
    /// `x_r = c_x + a cos s / (1 + sin² s)`, `y_r = c_y + a sin s cos s / (1 + sin² s)`.
    Lemniscate {
        /// Centre `[c_x, c_y]` in m.
        center: [f64; 2],
        /// Half-width `a` in m (> 0).
        a: f64,
        /// Parameter rate `ω` in rad/s (≠ 0).
        omega: f64,
        /// Phase `φ₀` in rad.
        phase: f64,
    },
}

/// The reference generator: a trajectory evaluated at any time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    trajectory: Trajectory,
}

impl Reference {
    /// A generator for `trajectory`.
    pub fn new(trajectory: Trajectory) -> Self {
        Self { trajectory }
    }

    /// The trajectory.
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// The reference at `t` seconds.
    pub fn at(&self, t: f64) -> ReferenceSample {
        match self.trajectory {
            Trajectory::Circle {
                center,
                radius,
                omega,
                phase,
            } => circle(center, radius, omega, phase, t),
            Trajectory::Lemniscate {
                center,
                a,
                omega,
                phase,
            } => lemniscate(center, a, omega, phase, t),
        }
    }
}

fn circle(c: [f64; 2], r: f64, w: f64, phase: f64, t: f64) -> ReferenceSample {
    let th = w * t + phase;
    let (s, co) = th.sin_cos();
    // Tangent direction is θ + π/2 for ω > 0 and θ − π/2 for ω < 0: continuous by construction.
    let psi = th + w.signum() * PI / 2.0;
    ReferenceSample {
        eta: [c[0] + r * co, c[1] + r * s, psi],
        eta_dot: [-r * w * s, r * w * co, w],
        eta_ddot: [-r * w * w * co, -r * w * w * s, 0.0],
    }
}

/// Lemniscate with `s = ωt + φ₀`; `p(s) = a [cos s, sin s cos s] / D`, `D = 1 + sin² s`.
///
/// Derivatives with respect to `s` (checked symbolically, and against finite differences in the
/// tests): `x' = −a sin s (3 − sin² s)/D²`, `y' = a (1 − 3 sin² s)/D²`,
/// `x'' = −a cos s (sin⁴ s − 12 sin² s + 3)/D³`, `y'' = −a (14 sin 2s + 3 sin 4s)/(4 D³)`;
/// time derivatives follow by the chain rule with `ds/dt = ω`.
fn lemniscate(c: [f64; 2], a: f64, w: f64, phase: f64, t: f64) -> ReferenceSample {
    let s = w * t + phase;
    let (sn, cs) = s.sin_cos();
    let s2 = sn * sn;
    let den = 1.0 + s2;
    let den2 = den * den;
    let den3 = den2 * den;
    let x = a * cs / den;
    let y = a * sn * cs / den;
    let dx = -a * sn * (3.0 - s2) / den2;
    let dy = a * (1.0 - 3.0 * s2) / den2;
    let ddx = -a * cs * (s2 * s2 - 12.0 * s2 + 3.0) / den3;
    let ddy = -a * (14.0 * (2.0 * s).sin() + 3.0 * (4.0 * s).sin()) / (4.0 * den3);
    let (psi, dpsi_ds, d2psi_ds2) = lemniscate_heading(s, w.signum());
    ReferenceSample {
        eta: [c[0] + x, c[1] + y, psi],
        eta_dot: [dx * w, dy * w, dpsi_ds * w],
        eta_ddot: [ddx * w * w, ddy * w * w, d2psi_ds2 * w * w],
    }
}

/// Continuous tangent heading `θ(s)` of the lemniscate for the direction `dir = sign(ω)`, with
/// `dθ/ds` and `d²θ/ds²`.
///
/// The tangent angle obeys `dθ/ds = (x'y'' − y'x'')/(x'² + y'²) = 3 cos s / (1 + sin² s)`, whose
/// integral is `3 atan(sin s)`; at `s = 0` the curve heads along +y, so
/// `θ(s) = π/2 + 3 atan(sin s)`. It is bounded (a figure-eight turns by zero net per lap), so the
/// heading never jumps and never drifts. For `ω < 0` the vessel runs the curve backwards: `θ + π`.
pub fn lemniscate_heading(s: f64, dir: f64) -> (f64, f64, f64) {
    let (sn, cs) = s.sin_cos();
    let den = 1.0 + sn * sn;
    let theta = FRAC_PI_2 + 3.0 * sn.atan();
    let dtheta = 3.0 * cs / den;
    let ddtheta = 3.0 * sn * (sn * sn - 3.0) / (den * den);
    let theta = if dir < 0.0 { theta + PI } else { theta };
    (theta, dtheta, ddtheta)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paths() -> Vec<Reference> {
        vec![
            Reference::new(Trajectory::Circle {
                center: [0.0, 5.0],
                radius: 5.0,
                omega: 0.1,
                phase: -FRAC_PI_2,
            }),
            Reference::new(Trajectory::Circle {
                center: [1.0, -2.0],
                radius: 3.0,
                omega: -0.3,
                phase: 0.4,
            }),
            Reference::new(Trajectory::Lemniscate {
                center: [0.0, 0.0],
                a: 8.0,
                omega: 0.0628,
                phase: -FRAC_PI_2,
            }),
            Reference::new(Trajectory::Lemniscate {
                center: [2.0, 1.0],
                a: 5.0,
                omega: -0.2,
                phase: 1.0,
            }),
        ]
    }

    #[test]
    fn analytic_derivatives_match_finite_differences() {
        let h = 1e-4;
        for r in paths() {
            for i in 0..400 {
                let t = i as f64 * 0.37;
                let (m, c, p) = (r.at(t - h), r.at(t), r.at(t + h));
                for j in 0..3 {
                    let fd1 = (p.eta[j] - m.eta[j]) / (2.0 * h);
                    let fd2 = (p.eta_dot[j] - m.eta_dot[j]) / (2.0 * h);
                    assert!(
                        (fd1 - c.eta_dot[j]).abs() < 1e-6 * (1.0 + fd1.abs()),
                        "{r:?} t={t} axis {j}: d/dt {fd1} vs {}",
                        c.eta_dot[j]
                    );
                    assert!(
                        (fd2 - c.eta_ddot[j]).abs() < 1e-6 * (1.0 + fd2.abs()),
                        "{r:?} t={t} axis {j}: d²/dt² {fd2} vs {}",
                        c.eta_ddot[j]
                    );
                }
            }
        }
    }

    #[test]
    fn heading_points_along_the_velocity() {
        for r in paths() {
            for i in 0..1000 {
                let c = r.at(i as f64 * 0.173);
                let dir = c.eta_dot[1].atan2(c.eta_dot[0]);
                let diff = (c.eta[2] - dir + PI).rem_euclid(TAU) - PI;
                assert!(diff.abs() < 1e-9, "{r:?}: ψ_r {} vs atan2 {dir}", c.eta[2]);
            }
        }
    }

    #[test]
    fn heading_is_continuous_over_many_laps() {
        for r in paths() {
            let dt = 0.01;
            let mut prev = r.at(0.0);
            // 20 laps of the slowest path.
            for k in 1..=2_000_000 {
                let c = r.at(k as f64 * dt);
                let jump = c.eta[2] - prev.eta[2];
                let bound = 2.0 * dt * prev.eta_dot[2].abs().max(c.eta_dot[2].abs()) + 1e-9;
                assert!(jump.abs() <= bound, "{r:?}: ψ jumps by {jump} at k={k}");
                prev = c;
            }
        }
    }

    #[test]
    fn chosen_starts_sit_at_the_origin() {
        let circle = paths()[0].at(0.0);
        assert!(circle.eta.iter().all(|v| v.abs() < 1e-12), "{circle:?}");
        let lem = paths()[2].at(0.0);
        assert!(lem.eta[0].abs() < 1e-12 && lem.eta[1].abs() < 1e-12);
        assert!(
            (lem.eta[2] + PI / 4.0).abs() < 1e-12,
            "ψ_r(0) = {}",
            lem.eta[2]
        );
    }
}
