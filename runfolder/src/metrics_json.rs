//! `metrics.json`: the paper's metrics of a run ([`Metrics`]), as the supervisor computes them
//! from the log's rows (`asv::metrics`) and the report and compare read them back.

use std::path::Path;

use serde::{Deserialize, Serialize};

/// `metrics.json`.
pub const METRICS_JSON: &str = "metrics.json";

/// Metrics of one axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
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
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct PositionMetrics {
    /// RMSE of the planar error.
    pub rmse: f64,
    /// IAE of the planar error.
    pub iae: f64,
}

/// A controller instance taking over (`metrics.json`'s `controller_timeline`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TimelineEntry {
    /// First tick of the instance's commands in the log.
    pub tick: u64,
    /// The instance, e.g. `fuzzy-pid#2`.
    pub controller: String,
}

/// `metrics.json`'s content.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Scenario name.
    pub scenario: String,
    /// The controller timeline in words: `pid`, or `pid → fuzzy-pid at tick 311` after a swap.
    pub controller: String,
    /// Every controller instance in the log, in order, from the log's `controller` column
    /// (scheduled swaps, `asv swap` and restarts alike). Absent (read as empty) in folders
    /// written before it was recorded.
    #[serde(default)]
    pub controller_timeline: Vec<TimelineEntry>,
    /// False when the run ended early (interrupted or failed): the log holds fewer ticks than
    /// the scenario asked for. Absent in folders written before runs were marked: those were
    /// complete.
    #[serde(default = "complete_by_default")]
    pub complete: bool,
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

fn complete_by_default() -> bool {
    true
}

impl Metrics {
    /// Writes `dir/metrics.json` atomically.
    pub fn write(&self, dir: &Path) -> Result<(), asv_files::WriteError> {
        crate::json::write(&dir.join(METRICS_JSON), self)
    }

    /// Reads `dir/metrics.json` (a regular file of at most [`crate::json::MAX_SUMMARY_BYTES`]).
    pub fn read(dir: &Path) -> Result<Self, String> {
        crate::json::read(&dir.join(METRICS_JSON), crate::json::MAX_SUMMARY_BYTES)
    }
}
