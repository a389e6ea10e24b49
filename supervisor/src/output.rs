//! Output folders and files (SPEC §7), shared by `asv simulate` and `asv run`.

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result};
use asv_controller::ControllerKind;
use serde::Serialize;

use crate::record::{write_log, TickRecord};
use crate::scenario::ScenarioError;

/// Input the user must fix (a bad scenario or argument): the binaries exit with code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

impl From<ScenarioError> for BadInput {
    fn from(e: ScenarioError) -> Self {
        BadInput(e.to_string())
    }
}

/// Creates the output folder: `out` if given, else a new `runs/<scenario>-<controller>-<n>`.
pub fn prepare_dir(out: Option<PathBuf>, scenario: &str, kind: ControllerKind) -> Result<PathBuf> {
    let dir = match out {
        Some(d) => d,
        None => {
            let stamp = SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            let base = PathBuf::from("runs").join(format!("{scenario}-{kind}-{stamp}"));
            let mut dir = base.clone();
            let mut n = 1;
            while dir.exists() {
                n += 1;
                dir = PathBuf::from(format!("{}-{n}", base.display()));
            }
            dir
        }
    };
    fs::create_dir_all(&dir)
        .with_context(|| format!("creating output folder {}", dir.display()))?;
    Ok(dir)
}

/// Creates a new folder `runs/<name>-<n>`.
pub fn prepare_named_dir(name: &str) -> Result<PathBuf> {
    let mut n = 1;
    loop {
        let dir = PathBuf::from("runs").join(format!("{name}-{n}"));
        if !dir.exists() {
            fs::create_dir_all(&dir)
                .with_context(|| format!("creating output folder {}", dir.display()))?;
            return Ok(dir);
        }
        n += 1;
    }
}

/// Writes `log.csv` into `dir`.
pub fn write_log_file(dir: &Path, records: &[TickRecord]) -> Result<()> {
    let path = dir.join("log.csv");
    let file = File::create(&path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = BufWriter::with_capacity(1 << 20, file);
    write_log(&mut w, records).with_context(|| format!("writing {}", path.display()))?;
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Writes a value as pretty JSON with a trailing newline.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value)?;
    text.push('\n');
    fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}
