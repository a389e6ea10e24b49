//! The paper's metrics (SPEC §4), computed from the log's rows alone so that anyone can
//! recompute them from `log.csv`.

use serde::Serialize;

use crate::record::TickRecord;

/// Metrics of one axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct AxisMetrics {
    /// `sqrt(mean e²)` (paper eq. 16).
    pub rmse: f64,
    /// `Σ|e|·dt` (paper eq. 17).
    pub iae: f64,
    /// `Σ t·|e|·dt`.
    pub itae: f64,
    /// `max |e|`.
    pub max_abs: f64,
    /// Mean error over the last 20 % of the ticks (steady-state bias, signed).
    pub final_bias: f64,
    /// Control effort `Σ|τ|·dt` of this axis' command component.
    pub effort: f64,
    /// Control smoothness as total variation `Σ|τ_k − τ_{k−1}|`.
    pub total_variation: f64,
}

/// Planar position error `sqrt(e_x² + e_y²)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct PositionMetrics {
    /// RMSE of the planar error.
    pub rmse: f64,
    /// IAE of the planar error.
    pub iae: f64,
}

/// `metrics.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metrics {
    /// Scenario name.
    pub scenario: String,
    /// Controller(s), e.g. `pid`, or `pid→fuzzy-pid` when the run swapped.
    pub controller: String,
    /// Ticks × dt.
    pub duration_s: f64,
    /// Number of rows.
    pub ticks: u64,
    /// North axis.
    pub x: AxisMetrics,
    /// East axis.
    pub y: AxisMetrics,
    /// Heading (errors wrapped).
    pub psi: AxisMetrics,
    /// Planar position.
    pub position: PositionMetrics,
}

/// Computes one axis' metrics from errors `e` and commands `tau` sampled every `dt` s from
/// `t = 0`.
pub fn axis_metrics(e: &[f64], tau: &[f64], dt: f64) -> AxisMetrics {
    let n = e.len();
    if n == 0 {
        return AxisMetrics::default();
    }
    let mut m = AxisMetrics::default();
    let mut sq = 0.0;
    for (k, (&ek, &tk)) in e.iter().zip(tau).enumerate() {
        let t = k as f64 * dt;
        sq += ek * ek;
        m.iae += ek.abs() * dt;
        m.itae += t * ek.abs() * dt;
        m.max_abs = m.max_abs.max(ek.abs());
        m.effort += tk.abs() * dt;
        if k > 0 {
            m.total_variation += (tk - tau[k - 1]).abs();
        }
    }
    m.rmse = (sq / n as f64).sqrt();
    let tail_start = n - (n / 5).max(1);
    let tail = &e[tail_start..];
    m.final_bias = tail.iter().sum::<f64>() / tail.len() as f64;
    m
}

/// All metrics of a run.
pub fn compute(scenario: &str, controller: &str, records: &[TickRecord], dt: f64) -> Metrics {
    let col = |f: &dyn Fn(&TickRecord) -> f64| records.iter().map(f).collect::<Vec<f64>>();
    let axis = |i: usize| axis_metrics(&col(&|r| r.error[i]), &col(&|r| r.tau[i]), dt);
    let planar = col(&|r| r.error[0].hypot(r.error[1]));
    let p = axis_metrics(&planar, &vec![0.0; planar.len()], dt);
    Metrics {
        scenario: scenario.to_string(),
        controller: controller.to_string(),
        duration_s: records.len() as f64 * dt,
        ticks: records.len() as u64,
        x: axis(0),
        y: axis(1),
        psi: axis(2),
        position: PositionMetrics {
            rmse: p.rmse,
            iae: p.iae,
        },
    }
}

/// A readable table of the metrics, for the terminal.
pub fn table(m: &Metrics) -> String {
    let mut s = format!(
        "{} / {}: {} ticks, {} s\n",
        m.scenario, m.controller, m.ticks, m.duration_s
    );
    s.push_str(&format!(
        "{:<9}{:>11}{:>11}{:>11}{:>11}{:>12}{:>11}{:>11}\n",
        "axis", "RMSE", "IAE", "ITAE", "max|e|", "final bias", "effort", "TV(τ)"
    ));
    for (name, a) in [("x [m]", &m.x), ("y [m]", &m.y), ("ψ [rad]", &m.psi)] {
        s.push_str(&format!(
            "{:<9}{:>11.6}{:>11.4}{:>11.2}{:>11.4}{:>12.6}{:>11.2}{:>11.2}\n",
            name, a.rmse, a.iae, a.itae, a.max_abs, a.final_bias, a.effort, a.total_variation
        ));
    }
    s.push_str(&format!(
        "{:<9}{:>11.6}{:>11.4}\n",
        "position", m.position.rmse, m.position.iae
    ));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_sequence() {
        // e = 1, −1, 2, −2, 0 at dt = 0.5; τ = 0, 2, −2, 2, 2.
        let e = [1.0, -1.0, 2.0, -2.0, 0.0];
        let tau = [0.0, 2.0, -2.0, 2.0, 2.0];
        let m = axis_metrics(&e, &tau, 0.5);
        assert!((m.rmse - (10.0f64 / 5.0).sqrt()).abs() < 1e-15);
        assert_eq!(m.iae, 3.0); // (1+1+2+2+0)·0.5
        assert_eq!(
            m.itae,
            0.5 * (0.0 * 1.0 + 0.5 * 1.0 + 1.0 * 2.0 + 1.5 * 2.0)
        ); // 2.75
        assert_eq!(m.max_abs, 2.0);
        assert_eq!(m.final_bias, 0.0); // last 20 % of 5 ticks: the last one
        assert_eq!(m.effort, 4.0); // (0+2+2+2+2)·0.5
        assert_eq!(m.total_variation, 2.0 + 4.0 + 4.0 + 0.0);
    }

    #[test]
    fn final_bias_is_the_tail_mean() {
        let e: Vec<f64> = (0..100).map(|k| if k >= 80 { 0.5 } else { 9.0 }).collect();
        let m = axis_metrics(&e, &vec![0.0; 100], 0.01);
        assert_eq!(m.final_bias, 0.5);
        let neg: Vec<f64> = e.iter().map(|v| -v).collect();
        assert_eq!(axis_metrics(&neg, &vec![0.0; 100], 0.01).final_bias, -0.5);
    }

    #[test]
    fn constant_error_gives_closed_forms() {
        let n = 1000;
        let dt = 0.01;
        let m = axis_metrics(&vec![-0.3; n], &vec![1.0; n], dt);
        assert!((m.rmse - 0.3).abs() < 1e-12);
        assert!((m.iae - 3.0).abs() < 1e-9);
        // Σ k·dt·0.3·dt = 0.3·dt²·n(n−1)/2
        assert!((m.itae - 0.3 * dt * dt * (n * (n - 1) / 2) as f64).abs() < 1e-9);
        assert!((m.effort - 10.0).abs() < 1e-9);
        assert_eq!(m.total_variation, 0.0);
    }
}
