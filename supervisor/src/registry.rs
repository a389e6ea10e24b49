//! Running sessions, so that `asv status` can list them and `asv swap` can find one: each
//! supervisor keeps a small JSON file in `$TMPDIR/asv-sessions/` while it runs.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use asv_controller::ControllerKind;
use serde::{Deserialize, Serialize};

use crate::scenario::Scenario;

/// One running session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionInfo {
    /// The run's id (its iceoryx2 prefix), for `asv swap --run`.
    pub run: String,
    /// The supervisor's pid.
    pub pid: u32,
    /// Scenario name.
    pub scenario: String,
    /// Active controller, e.g. `fuzzy-pid#2`.
    pub controller: String,
    /// Unix time the run started, s.
    pub started: u64,
}

/// The folder of the session files.
pub fn dir() -> PathBuf {
    std::env::temp_dir().join("asv-sessions")
}

/// Registers this process's run; returns the file to remove at the end.
pub fn register(run: &str, scenario: &Scenario, kind: ControllerKind) -> Result<PathBuf> {
    let d = dir();
    std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
    let info = SessionInfo {
        run: run.to_string(),
        pid: std::process::id(),
        scenario: scenario.name.clone(),
        controller: format!("{kind}#1"),
        started: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs()),
    };
    let path = d.join(format!("{run}.json"));
    std::fs::write(&path, serde_json::to_string(&info)?)?;
    Ok(path)
}

/// Records a new active controller.
pub fn update_controller(path: &Path, controller: &str) -> Result<()> {
    let mut info: SessionInfo = serde_json::from_str(&std::fs::read_to_string(path)?)?;
    info.controller = controller.to_string();
    std::fs::write(path, serde_json::to_string(&info)?)?;
    Ok(())
}

/// The sessions whose supervisor is alive (files of dead ones are removed).
pub fn list() -> Vec<SessionInfo> {
    let Ok(entries) = std::fs::read_dir(dir()) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for e in entries.flatten() {
        let path = e.path();
        let Some(info) = std::fs::read_to_string(&path)
            .ok()
            .and_then(|t| serde_json::from_str::<SessionInfo>(&t).ok())
        else {
            continue;
        };
        // SAFETY: kill with signal 0 only checks that the process exists.
        if unsafe { libc::kill(info.pid as i32, 0) } == 0 {
            out.push(info);
        } else {
            let _ = std::fs::remove_file(&path);
        }
    }
    out.sort_by_key(|i| i.started);
    out
}
