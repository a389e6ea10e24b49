//! Writing a folder's file atomically: the whole content under `NAME.partial` (created new,
//! 0600, never through an existing file or symlink), then renamed over `NAME` (which replaces
//! a symlink, not its target). Every file of a run folder is written this way.

use std::fs::{self, File, OpenOptions};
use std::io::{self, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::Serialize;

/// The suffix of a file being written.
pub const PARTIAL: &str = ".partial";

/// A file or folder could not be written (disk full, permissions): exit code 1.
#[derive(Debug, thiserror::Error)]
#[error("{}: {what}: {cause}", path.display())]
pub struct WriteError {
    /// The file or folder.
    pub path: PathBuf,
    /// What was being done.
    pub what: &'static str,
    /// Why it failed (in the message, not a separate source, so it is printed once).
    pub cause: io::Error,
}

/// The [`WriteError`] of doing `what` to `path`.
pub(crate) fn write_err<'a>(
    path: &'a Path,
    what: &'static str,
) -> impl FnOnce(io::Error) -> WriteError + 'a {
    move |cause| WriteError {
        path: path.to_path_buf(),
        what,
        cause,
    }
}

/// `dir/NAME.partial`.
pub(crate) fn partial_path(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!("{name}{PARTIAL}"))
}

/// Creates `dir/NAME.partial` new (never through an existing file or symlink), mode 0600.
pub fn create_partial(dir: &Path, name: &str) -> Result<(PathBuf, File), WriteError> {
    let path = partial_path(dir, name);
    let file = OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
        .open(&path)
        .map_err(write_err(&path, "creating"))?;
    Ok((path, file))
}

/// Gives `dir/NAME.partial` its final name.
pub fn commit(dir: &Path, name: &str) -> Result<(), WriteError> {
    let final_path = dir.join(name);
    fs::rename(partial_path(dir, name), &final_path).map_err(write_err(&final_path, "renaming"))
}

/// Writes `dir/NAME` atomically: the whole content under `NAME.partial` (created new, 0600,
/// never through a symlink), then renamed over `NAME` (which replaces a symlink, not its
/// target).
pub fn write_file(dir: &Path, name: &str, content: &[u8]) -> Result<(), WriteError> {
    let (path, mut file) = create_partial(dir, name)?;
    file.write_all(content)
        .and_then(|()| file.sync_all())
        .map_err(write_err(&path, "writing"))?;
    commit(dir, name)
}

/// Writes a value as pretty JSON with a trailing newline (atomically, 0600, beside a
/// `NAME.partial` that never follows a symlink).
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value)?;
    text.push('\n');
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .with_context(|| format!("{}: not a file name", path.display()))?
        .to_string_lossy()
        .into_owned();
    Ok(write_file(dir, &name, text.as_bytes())?)
}
