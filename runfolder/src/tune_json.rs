//! `tune.json`: what `asv tune` found ([`TuneResult`]), under which cost, and how
//! long it took.

use std::path::Path;

use serde::{Deserialize, Serialize};

/// Its name in a tune's folder.
pub const TUNE_JSON: &str = "tune.json";

/// `tune.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TuneJson {
    /// The result.
    #[serde(flatten)]
    pub result: TuneResult,
    /// The cost's weight on the command's total variation.
    pub lambda_total_variation: f64,
    /// The cost's weight on saturation.
    pub mu_saturation: f64,
    /// Wall-clock time of the optimisation, s.
    pub wall_time_s: f64,
    /// Evaluations per second of wall-clock time.
    pub evaluations_per_s: f64,
    /// Threads the evaluations ran on.
    pub threads: usize,
}

impl TuneJson {
    /// Writes `DIR/tune.json` atomically.
    pub fn write(&self, dir: &Path) -> Result<(), asv_files::WriteError> {
        crate::json::write(&dir.join(TUNE_JSON), self)
    }

    /// Reads `DIR/tune.json` back.
    pub fn read(dir: &Path) -> Result<Self, String> {
        crate::json::read(&dir.join(TUNE_JSON), crate::json::MAX_SUMMARY_BYTES)
    }
}

/// What tuning found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TuneResult {
    /// The law tuned.
    pub controller: String,
    /// The parameters, in order, with their start and tuned values.
    pub parameters: Vec<TunedParam>,
    /// The cost at the start (the scenarios' own values for this law).
    pub start_cost: f64,
    /// The cost of the tuned values.
    pub best_cost: f64,
    /// Each trajectory's IAE per axis, at the start and tuned.
    pub trajectories: Vec<TrajectoryResult>,
    /// Cost evaluations made.
    pub evaluations: usize,
    /// Particles and iterations of the swarm.
    pub particles: usize,
    /// Swarm iterations after the first population.
    pub iterations: u64,
    /// The seed.
    pub seed: u64,
}

/// A tuned parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TunedParam {
    /// Its key, e.g. `controller.gains.kp[0]`.
    pub name: String,
    /// Its starting value.
    pub start: f64,
    /// Its tuned value.
    pub tuned: f64,
}

/// A trajectory's IAE per axis `[x, y, ψ]` before and after.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryResult {
    /// The scenario's name.
    pub scenario: String,
    /// IAE at the start.
    pub start_iae: [f64; 3],
    /// IAE tuned.
    pub tuned_iae: [f64; 3],
    /// The cost of this trajectory alone at the start and tuned.
    pub start_cost: f64,
    /// ... and tuned.
    pub tuned_cost: f64,
}
