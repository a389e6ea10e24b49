//! `logs/`: what each process of a live run wrote to its stderr, and the supervisor's own log,
//! one file a source (`logs/plant.log`, `controller.log` with every epoch's lines,
//! `reference.log`, `bridge.log`, `supervisor.log`), each line behind its source's prefix
//! (`[controller#2] …`), each file at most [`MAX_LOG_BYTES`]. The live supervisor writes them
//! (`asv::live::console`), `asv logs` prints them.

use std::path::{Path, PathBuf};

/// The folder of the logs in a run folder.
pub const LOGS_DIR: &str = "logs";
/// The suffix of a log file.
pub const LOG_SUFFIX: &str = ".log";
/// The logs there may be, in the order `asv logs` prints them.
pub const LOG_NAMES: [&str; 5] = ["supervisor", "plant", "controller", "reference", "bridge"];
/// A log file's largest size, bytes: what would pass it is dropped, and the file ends with a
/// line saying how much.
pub const MAX_LOG_BYTES: u64 = 4 << 20;

/// The file of log `name` in run folder `dir`: its final name, or while the run is live (or
/// if it was killed) its `.partial` one; `None` when it has neither.
pub fn log_file(dir: &Path, name: &str) -> Option<PathBuf> {
    let logs = dir.join(LOGS_DIR);
    let done = logs.join(format!("{name}{LOG_SUFFIX}"));
    let live = logs.join(format!("{name}{LOG_SUFFIX}{}", asv_files::PARTIAL));
    [done, live]
        .into_iter()
        .find(|p| std::fs::symlink_metadata(p).is_ok_and(|m| m.is_file()))
}

/// The text of log `name` of run folder `dir` (a regular file, never through a link, at most
/// [`MAX_LOG_BYTES`] and a final line); `Ok(None)` when the run has no such log.
pub fn read_log(dir: &Path, name: &str) -> Result<Option<String>, String> {
    let Some(path) = log_file(dir, name) else {
        return Ok(None);
    };
    let text = asv_files::read_text(&path, MAX_LOG_BYTES + 4096, asv_files::Links::Refuse)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(Some(text))
}
