//! The run folder's formats, one type a file, each writing and reading it: `timing.json`
//! ([`timing_json::Timing`]), `run.json` ([`run_json::RunInfo`]), `replay.json`
//! ([`replay_json::ReplayJson`]), `summary.json` ([`summary_json::SummaryJson`]) and
//! `tune.json` ([`tune_json::TuneJson`]). `log.csv`, `timing.csv`, `histograms/` and
//! `run.mcap` are [`crate::record`]'s, `metrics.json` [`crate::metrics`]'s, the session
//! registry [`crate::live::registry`]'s; [`atomic`] writes each of them.
//! Nothing here knows the live loop: the report, replay, compare and bench read a finished
//! folder through these types alone. docs/file-formats.md lists them.

pub mod atomic;
pub mod json;
pub mod replay_json;
pub mod run_json;
pub mod summary_json;
pub mod timing_json;
pub mod tune_json;

#[cfg(test)]
mod tests;
