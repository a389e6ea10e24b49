//! `replay.json`: what `asv replay` replayed, against what, and how far the replay's commands
//! are from the recorded ones ([`crate::offline::replay::ReplaySummary`]).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::offline::replay::ReplaySummary;

/// Its name in a replay's folder.
pub const REPLAY_JSON: &str = "replay.json";

/// `replay.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayJson {
    /// The run folder replayed, as the user named it.
    pub source: String,
    /// The per-axis summary.
    #[serde(flatten)]
    pub summary: ReplaySummary,
    /// `--tolerance`, if given.
    pub tolerance: Option<f64>,
}

impl ReplayJson {
    /// Writes `DIR/replay.json` atomically.
    pub fn write(&self, dir: &Path) -> anyhow::Result<()> {
        super::atomic::write_json(&dir.join(REPLAY_JSON), self)
    }

    /// Reads `DIR/replay.json` back.
    pub fn read(dir: &Path) -> Result<Self, String> {
        super::json::read(&dir.join(REPLAY_JSON), super::json::MAX_SUMMARY_BYTES)
    }
}
