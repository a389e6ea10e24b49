//! `replay.json`: what `asv replay` replayed, against what, and how far the replay's commands
//! are from the recorded ones ([`ReplaySummary`]).

use std::path::Path;

use serde::{Deserialize, Serialize};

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
    pub fn write(&self, dir: &Path) -> Result<(), asv_files::WriteError> {
        crate::json::write(&dir.join(REPLAY_JSON), self)
    }

    /// Reads `DIR/replay.json` back.
    pub fn read(dir: &Path) -> Result<Self, String> {
        crate::json::read(&dir.join(REPLAY_JSON), crate::json::MAX_SUMMARY_BYTES)
    }
}

/// Per-axis summary of a replay (`replay.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplaySummary {
    /// Ticks replayed.
    pub ticks: u64,
    /// Ticks whose replayed command equals the recorded one to the bit, on every axis.
    pub identical_ticks: u64,
    /// The first tick that differs.
    pub first_difference: Option<u64>,
    /// `max |Δτ|` per axis (N, N, N·m); infinite where either side was not a number.
    #[serde(deserialize_with = "infinite_where_null")]
    pub max_abs_difference: [f64; 3],
    /// RMS of `Δτ` per axis.
    pub rms_difference: [f64; 3],
    /// The recorded controllers, e.g. `pid#1 → fuzzy-pid#2`.
    pub recorded: String,
    /// The replayed ones.
    pub replayed: String,
}

/// JSON has no infinity, so `serde_json` writes an infinite `max |Δτ|` as `null`: read it back
/// as the infinity it was (a side that was not a number), so a folder reads what it wrote.
fn infinite_where_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
    let v: [Option<f64>; 3] = Deserialize::deserialize(d)?;
    Ok(v.map(|x| x.unwrap_or(f64::INFINITY)))
}
