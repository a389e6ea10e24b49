//! `summary.json`: a study's size, cost and its [`Summary`] (the paired
//! Fuzzy-PID − PID differences over the seeds).

use std::path::Path;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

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
    pub fn write(&self, dir: &Path) -> Result<(), asv_files::WriteError> {
        crate::json::write(&dir.join(SUMMARY_JSON), self)
    }

    /// Reads `DIR/summary.json` back.
    pub fn read(dir: &Path) -> Result<Self, String> {
        crate::json::read(&dir.join(SUMMARY_JSON), crate::json::MAX_SUMMARY_BYTES)
    }
}

/// A mean with its 95 % confidence interval (`half_width` NaN with fewer than two values).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// Values.
    pub n: u64,
    /// Their mean.
    pub mean: f64,
    /// Half the width of the 95 % interval of the mean, `t_{0.975,n−1}·s/√n`.
    pub half_width: f64,
}

impl Estimate {
    /// Whether the interval holds 0 (so the sign is not established); true without one.
    pub fn includes_zero(&self) -> bool {
        !(self.half_width.is_finite()
            && (self.mean - self.half_width > 0.0 || self.mean + self.half_width < 0.0))
    }
}

/// A group's estimates: one per metric of [`METRICS`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Group {
    /// The path's label.
    pub label: String,
    /// The case.
    pub case: String,
    /// The controller (a summary), or `fuzzy-pid − pid` (a paired difference).
    pub controller: String,
    /// One per metric.
    pub metrics: BTreeMap<String, Estimate>,
}

/// The summary: each (path, case, controller)'s means, and each (path, case)'s paired
/// difference Fuzzy-PID − PID over the seeds both have.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Means with their intervals.
    pub groups: Vec<Group>,
    /// Paired differences with their intervals.
    pub differences: Vec<Group>,
}
