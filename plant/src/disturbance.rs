//! Environmental disturbance `ω(t)` (paper eq. 11–12), given in the earth frame.
//!
//! It enters the kinetics as `τ_d = R(ψ)ᵀ ω(t)`. The Gauss–Markov kind is driven by a seeded
//! generator stepped once per tick, so a run is reproducible bit for bit.

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};

/// How `ω(t)` is produced; `None` is the paper's calm water.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum DisturbanceSpec {
    /// Calm water: `ω = 0`.
    #[default]
    None,
    /// A constant earth-frame force/moment `[N, N, N·m]`.
    Constant {
        /// `ω` in N, N, N·m.
        value: [f64; 3],
    },
    /// `ω_i(t) = a_i sin(2π f_i t + φ_i)`.
    Sinusoid {
        /// Amplitudes in N, N, N·m.
        amplitude: [f64; 3],
        /// Frequencies in Hz.
        frequency: [f64; 3],
        /// Phases in rad.
        phase: [f64; 3],
    },
    /// First-order Gauss–Markov `ω̇ = −ω/T + w`, discretised exactly per tick:
    /// `ω_{k+1} = a ω_k + σ sqrt(1 − a²) n_k`, `a = exp(−dt/T)`, so `σ` is the stationary
    /// standard deviation. Held constant over each tick.
    GaussMarkov {
        /// Correlation time `T` per axis, s (> 0).
        time_constant: [f64; 3],
        /// Stationary standard deviation per axis, N, N, N·m.
        sigma: [f64; 3],
        /// Mean per axis (a slowly varying bias around this value).
        #[serde(default)]
        mean: [f64; 3],
        /// Seed of the generator.
        seed: u64,
    },
}

/// A running disturbance: the spec plus its generator state.
#[derive(Debug, Clone)]
pub struct Disturbance {
    spec: DisturbanceSpec,
    /// Gauss–Markov deviation from the mean at the current tick.
    gm_state: Vector3<f64>,
    rng: Pcg64Mcg,
}

impl Disturbance {
    /// Starts a disturbance; the Gauss–Markov process starts at its mean.
    pub fn new(spec: DisturbanceSpec) -> Self {
        let seed = match spec {
            DisturbanceSpec::GaussMarkov { seed, .. } => seed,
            _ => 0,
        };
        Self {
            spec,
            gm_state: Vector3::zeros(),
            rng: Pcg64Mcg::seed_from_u64(seed),
        }
    }

    /// Earth-frame `ω(t)` in N, N, N·m. Pure in `t` for the deterministic kinds; for
    /// Gauss–Markov, the value of the current tick.
    #[inline]
    pub fn omega(&self, t: f64) -> Vector3<f64> {
        match self.spec {
            DisturbanceSpec::None => Vector3::zeros(),
            DisturbanceSpec::Constant { value } => Vector3::from(value),
            DisturbanceSpec::Sinusoid {
                amplitude,
                frequency,
                phase,
            } => Vector3::from_fn(|i, _| {
                amplitude[i] * (std::f64::consts::TAU * frequency[i] * t + phase[i]).sin()
            }),
            DisturbanceSpec::GaussMarkov { mean, .. } => Vector3::from(mean) + self.gm_state,
        }
    }

    /// Whether `ω` changes within a tick (and so must be evaluated at each RK4 stage time).
    #[inline]
    pub fn varies_within_tick(&self) -> bool {
        matches!(self.spec, DisturbanceSpec::Sinusoid { .. })
    }

    /// Advances the Gauss–Markov process by one tick of `dt` seconds.
    pub fn advance(&mut self, dt: f64) {
        if let DisturbanceSpec::GaussMarkov {
            time_constant,
            sigma,
            ..
        } = self.spec
        {
            for i in 0..3 {
                let a = (-dt / time_constant[i]).exp();
                let n: f64 = StandardNormal.sample(&mut self.rng);
                self.gm_state[i] = a * self.gm_state[i] + sigma[i] * (1.0 - a * a).sqrt() * n;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gm(seed: u64) -> Disturbance {
        Disturbance::new(DisturbanceSpec::GaussMarkov {
            time_constant: [5.0, 5.0, 5.0],
            sigma: [1.0, 2.0, 0.1],
            mean: [0.0; 3],
            seed,
        })
    }

    #[test]
    fn gauss_markov_is_reproducible_and_seed_dependent() {
        let (mut a, mut b, mut c) = (gm(7), gm(7), gm(8));
        let mut differs = false;
        for k in 0..1000 {
            a.advance(0.01);
            b.advance(0.01);
            c.advance(0.01);
            let t = k as f64 * 0.01;
            assert_eq!(a.omega(t), b.omega(t));
            differs |= a.omega(t) != c.omega(t);
        }
        assert!(differs, "another seed must give another realisation");
    }

    #[test]
    fn gauss_markov_has_its_stationary_spread() {
        let mut d = gm(1);
        let n = 200_000;
        let mut sum_sq = Vector3::zeros();
        for _ in 0..n {
            d.advance(0.1);
            let w = d.omega(0.0);
            sum_sq += w.component_mul(&w);
        }
        let std = (sum_sq / n as f64).map(f64::sqrt);
        for (got, want) in std.iter().zip([1.0, 2.0, 0.1]) {
            assert!((got / want - 1.0).abs() < 0.05, "σ {got} vs {want}");
        }
    }

    #[test]
    fn sinusoid_and_constant_are_functions_of_time() {
        let s = Disturbance::new(DisturbanceSpec::Sinusoid {
            amplitude: [1.0, 0.0, 2.0],
            frequency: [0.25, 1.0, 0.5],
            phase: [0.0, 0.0, 0.0],
        });
        assert!((s.omega(1.0)[0] - 1.0).abs() < 1e-12);
        assert!(s.omega(1.0)[2].abs() < 1e-12);
        let c = Disturbance::new(DisturbanceSpec::Constant {
            value: [1.0, -2.0, 0.5],
        });
        assert_eq!(c.omega(3.0), Vector3::new(1.0, -2.0, 0.5));
    }
}
