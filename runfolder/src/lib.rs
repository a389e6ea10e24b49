//! The run folder's formats, one type a file, each writing and reading it, so that the live
//! supervisor, the offline tools (report, replay, compare, study, tune, bench) and the tests
//! agree on every byte:
//!
//! - `log.csv`, `timing.csv`, `histograms/` and `run.mcap`: [`record`];
//! - `timing.json`: [`timing_json::Timing`]; `metrics.json`: [`metrics_json::Metrics`];
//! - `run.json`: [`run_json::RunInfo`]; `replay.json`: [`replay_json::ReplayJson`];
//! - `logs/`, each process's lines: [`logs`];
//! - a study's `summary.json`: [`summary_json::SummaryJson`]; `tune.json`:
//!   [`tune_json::TuneJson`].
//!
//! Each is written atomically (`asv_files::atomic`: 0600, never through a symlink) and read
//! back bounded ([`json::read`], [`record::LogReader`]). Nothing here knows iceoryx2, the live
//! loop, plotting or the command line. docs/file-formats.md lists the files.

pub mod json;
pub mod logs;
pub mod metrics_json;
pub mod record;
pub mod replay_json;
pub mod run_json;
pub mod summary_json;
pub mod timing_json;
pub mod tune_json;

#[cfg(test)]
mod tests;
