//! `summary.json`: a study's size, cost and its [`crate::offline::study::Summary`] (the paired
//! Fuzzy-PID − PID differences over the seeds).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::offline::study::Summary;

/// Its name in a study's folder.
pub const SUMMARY_JSON: &str = "summary.json";

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SummaryJson {
    /// The study's name.
    pub name: String,
    /// Simulations run.
    pub runs: usize,
    /// Wall-clock time of the study, s.
    pub wall_time_s: f64,
    /// Threads the simulations ran on.
    pub threads: usize,
    /// The paired differences.
    #[serde(flatten)]
    pub summary: Summary,
}

impl SummaryJson {
    /// Writes `DIR/summary.json` atomically.
    pub fn write(&self, dir: &Path) -> anyhow::Result<()> {
        super::atomic::write_json(&dir.join(SUMMARY_JSON), self)
    }

    /// Reads `DIR/summary.json` back.
    pub fn read(dir: &Path) -> Result<Self, String> {
        super::json::read(&dir.join(SUMMARY_JSON), super::json::MAX_SUMMARY_BYTES)
    }
}
