//! `tune.json`: what `asv tune` found ([`crate::offline::tune::TuneResult`]), under which cost, and how
//! long it took.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::offline::tune::TuneResult;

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
    pub fn write(&self, dir: &Path) -> anyhow::Result<()> {
        super::atomic::write_json(&dir.join(TUNE_JSON), self)
    }

    /// Reads `DIR/tune.json` back.
    pub fn read(dir: &Path) -> Result<Self, String> {
        super::json::read(&dir.join(TUNE_JSON), super::json::MAX_SUMMARY_BYTES)
    }
}
