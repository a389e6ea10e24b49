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
    /// First-order wave forces: `ω_i(t) = g_i ζ(t)`, with the wave elevation
    /// `ζ(t) = Σ_j a_j cos(Ω_j t + φ_j)` a sum of `components` sinusoids whose amplitudes
    /// `a_j = sqrt(2 S(Ω_j) ΔΩ)` follow a JONSWAP spectrum `S` of significant height `hs` and
    /// peak period `tp` (DNV-RP-C205), over `[0.5, 3]·ω_p` in equal bins, each frequency
    /// jittered within its bin and each phase uniform, both from `seed`.
    Waves {
        /// Significant wave height `H_s`, m (> 0).
        hs: f64,
        /// Peak period `T_p`, s (> 0).
        tp: f64,
        /// Peak enhancement `γ` (1 to 10; 3.3 is the North Sea's, 1 Pierson–Moskowitz).
        #[serde(default = "default_gamma")]
        gamma: f64,
        /// Force per metre of elevation per axis: N/m, N/m, N·m/m.
        gain: [f64; 3],
        /// Sinusoids in the sum (1 to [`MAX_WAVE_COMPONENTS`]).
        #[serde(default = "default_components")]
        components: u32,
        /// Seed of the frequencies' jitter and the phases.
        seed: u64,
    },
}

/// The most sinusoids a wave disturbance sums.
pub const MAX_WAVE_COMPONENTS: u32 = 256;

/// The peak enhancement `γ` when none is given (JONSWAP's North Sea).
pub const DEFAULT_GAMMA: f64 = 3.3;
/// The sinusoids a wave disturbance sums when not told.
pub const DEFAULT_WAVE_COMPONENTS: u32 = 64;

fn default_gamma() -> f64 {
    DEFAULT_GAMMA
}

fn default_components() -> u32 {
    DEFAULT_WAVE_COMPONENTS
}

/// The JONSWAP spectrum `S(ω)` of significant height `hs` (m), peak frequency `wp` (rad/s)
/// and peak enhancement `gamma`, m²·s (DNV-RP-C205 §3.5.5): the Pierson–Moskowitz spectrum
/// times `γ^exp(−(ω−ω_p)²/(2σ²ω_p²))`, normalised by `1 − 0.287 ln γ`.
pub fn jonswap(w: f64, hs: f64, wp: f64, gamma: f64) -> f64 {
    if w <= 0.0 {
        return 0.0;
    }
    let pm = 5.0 / 16.0 * hs * hs * wp.powi(4) * w.powi(-5) * (-1.25 * (w / wp).powi(-4)).exp();
    let sigma = if w <= wp { 0.07 } else { 0.09 };
    let r = (-(w - wp).powi(2) / (2.0 * sigma * sigma * wp * wp)).exp();
    (1.0 - 0.287 * gamma.ln()) * pm * gamma.powf(r)
}

/// The wave components `(Ω_j, a_j, φ_j)` of a [`DisturbanceSpec::Waves`].
fn wave_components(hs: f64, tp: f64, gamma: f64, n: u32, seed: u64) -> Vec<[f64; 3]> {
    use rand::Rng;
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let wp = std::f64::consts::TAU / tp;
    let (lo, hi) = (0.5 * wp, 3.0 * wp);
    let n = n.clamp(1, MAX_WAVE_COMPONENTS);
    let dw = (hi - lo) / f64::from(n);
    (0..n)
        .map(|j| {
            let w = lo + dw * (f64::from(j) + rng.gen::<f64>());
            let phase = std::f64::consts::TAU * rng.gen::<f64>();
            [w, (2.0 * jonswap(w, hs, wp, gamma) * dw).sqrt(), phase]
        })
        .collect()
}

/// A running disturbance: the spec plus its generator state.
#[derive(Debug, Clone)]
pub struct Disturbance {
    spec: DisturbanceSpec,
    /// Gauss–Markov deviation from the mean at the current tick.
    gm_state: Vector3<f64>,
    rng: Pcg64Mcg,
    /// Waves: `(Ω_j, a_j, φ_j)`, built once (no allocation per tick).
    waves: Vec<[f64; 3]>,
}

impl Disturbance {
    /// Starts a disturbance; the Gauss–Markov process starts at its mean.
    pub fn new(spec: DisturbanceSpec) -> Self {
        let seed = match spec {
            DisturbanceSpec::GaussMarkov { seed, .. } => seed,
            _ => 0,
        };
        let waves = match spec {
            DisturbanceSpec::Waves {
                hs,
                tp,
                gamma,
                components,
                seed,
                ..
            } => wave_components(hs, tp, gamma, components, seed),
            _ => Vec::new(),
        };
        Self {
            spec,
            gm_state: Vector3::zeros(),
            rng: Pcg64Mcg::seed_from_u64(seed),
            waves,
        }
    }

    /// Waves: the elevation `ζ(t)`, m (0 for the other kinds).
    pub fn elevation(&self, t: f64) -> f64 {
        self.waves
            .iter()
            .map(|[w, a, phase]| a * (w * t + phase).cos())
            .sum()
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
            DisturbanceSpec::Waves { gain, .. } => Vector3::from(gain) * self.elevation(t),
        }
    }

    /// Whether `ω` changes within a tick (and so must be evaluated at each RK4 stage time).
    #[inline]
    pub fn varies_within_tick(&self) -> bool {
        matches!(
            self.spec,
            DisturbanceSpec::Sinusoid { .. } | DisturbanceSpec::Waves { .. }
        )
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

    fn waves(seed: u64) -> Disturbance {
        Disturbance::new(DisturbanceSpec::Waves {
            hs: 0.5,
            tp: 4.0,
            gamma: 3.3,
            gain: [10.0, 20.0, 1.0],
            components: 128,
            seed,
        })
    }

    #[test]
    fn waves_have_the_spectrum_s_variance_and_peak() {
        // m0 = ∫S dω = H_s²/16 for JONSWAP (to about 1 % with the DNV normalisation); the
        // band [0.5, 3]·ω_p holds almost all of it.
        let (hs, tp) = (0.5, 4.0);
        let wp = std::f64::consts::TAU / tp;
        let m0_band: f64 = (0..200_000)
            .map(|i| {
                let w = 0.5 * wp + 2.5 * wp * (i as f64 + 0.5) / 200_000.0;
                jonswap(w, hs, wp, 3.3) * 2.5 * wp / 200_000.0
            })
            .sum();
        assert!(
            (m0_band / (hs * hs / 16.0) - 1.0).abs() < 0.05,
            "m0 {m0_band}"
        );
        // The sum's variance Σ a_j²/2 is that band's m0, and over a long record the
        // elevation's sample variance is too.
        let d = waves(3);
        let sum: f64 = d.waves.iter().map(|c| c[1] * c[1] / 2.0).sum();
        assert!(
            (sum / m0_band - 1.0).abs() < 0.05,
            "Σa²/2 {sum} vs {m0_band}"
        );
        let n = 200_000;
        let var: f64 = (0..n)
            .map(|k| d.elevation(k as f64 * 0.05).powi(2))
            .sum::<f64>()
            / n as f64;
        assert!(
            (var / sum - 1.0).abs() < 0.1,
            "sample variance {var} vs {sum}"
        );
        // The peak is at ω_p, and γ raises it.
        let peak = (1..400)
            .map(|i| 0.5 * wp + 2.5 * wp * i as f64 / 400.0)
            .max_by(|a, b| jonswap(*a, hs, wp, 3.3).total_cmp(&jonswap(*b, hs, wp, 3.3)))
            .expect("a peak");
        assert!((peak / wp - 1.0).abs() < 0.02, "peak {peak} vs {wp}");
        assert!(jonswap(wp, hs, wp, 3.3) > jonswap(wp, hs, wp, 1.0));
        // Forces are the elevation times each axis' gain.
        let w = d.omega(12.3);
        assert_eq!(w[1], 20.0 * d.elevation(12.3));
        assert!(d.varies_within_tick());
    }

    #[test]
    fn waves_are_reproducible_and_seed_dependent() {
        let (a, b, c) = (waves(1), waves(1), waves(2));
        for k in 0..100 {
            let t = k as f64 * 0.37;
            assert_eq!(a.omega(t), b.omega(t));
        }
        assert_ne!(a.omega(5.0), c.omega(5.0));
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
