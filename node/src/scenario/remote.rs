//! The `[remote]` table: how a run that a controller on another host may command behaves when
//! the link to it fails (docs/remote.md). Only `asv run --remote` reads it.

use std::path::{Path, PathBuf};

use asv_controller::ControllerKind;
use serde::Deserialize;

use super::error::ScenarioError;

/// Shortest and longest `remote.link_timeout`, s.
pub const LINK_TIMEOUT_LIMITS: (f64, f64) = (0.02, 60.0);

/// `[remote]` as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RemoteFile {
    /// `None`: [`DEFAULT_LINK_TIMEOUT`], or two ticks where those are longer.
    #[serde(default)]
    link_timeout: Option<f64>,
    #[serde(default = "default_fallback")]
    fallback: ControllerKind,
    #[serde(default)]
    credentials: Option<PathBuf>,
}

impl Default for RemoteFile {
    fn default() -> Self {
        Self {
            link_timeout: None,
            fallback: default_fallback(),
            credentials: None,
        }
    }
}

/// `remote.link_timeout` when the file gives none, s.
pub const DEFAULT_LINK_TIMEOUT: f64 = 0.5;

fn default_fallback() -> ControllerKind {
    ControllerKind::Pid
}

/// `[remote]`, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct RemoteSettings {
    /// How long a remote controller in command may stay silent (no command, no heartbeat)
    /// before the loop is handed to the local fallback, s.
    pub link_timeout: f64,
    /// The local controller that shadows a remote one and takes over when its link fails.
    pub fallback: ControllerKind,
    /// The credentials file (`user:password` lines) for the Zenoh listener, relative paths
    /// taken from the scenario file's folder; `asv run --credentials` overrides it.
    pub credentials: Option<PathBuf>,
}

impl RemoteFile {
    /// Checks the table of the scenario at `path` (a tick of `dt` s).
    pub(super) fn validate(self, path: &Path, dt: f64) -> Result<RemoteSettings, ScenarioError> {
        let err = |key: &str, reason: String| ScenarioError {
            file: path.to_path_buf(),
            key: key.to_string(),
            reason,
        };
        let (lo, hi) = LINK_TIMEOUT_LIMITS;
        let lo = lo.max(2.0 * dt);
        let link_timeout = self.link_timeout.unwrap_or(DEFAULT_LINK_TIMEOUT.max(lo));
        if !(lo..=hi).contains(&link_timeout) {
            return Err(err(
                "remote.link_timeout",
                format!(
                    "must be between {lo} s (two ticks at least) and {hi} s, got {link_timeout}"
                ),
            ));
        }
        let credentials = self.credentials.map(|c| match c.is_absolute() {
            true => c,
            false => path.parent().unwrap_or(Path::new(".")).join(c),
        });
        Ok(RemoteSettings {
            link_timeout,
            fallback: self.fallback,
            credentials,
        })
    }
}
