//! Writing one of the folder's JSON files, and reading it back: bounded, never through a symlink, the error
//! naming the file.

use std::io;
use std::path::Path;

use asv_files::WriteError;
use serde::de::DeserializeOwned;
use serde::Serialize;

/// The largest summary file read back (`replay.json`, `summary.json`, `tune.json`), bytes:
/// each is a few kB.
pub const MAX_SUMMARY_BYTES: u64 = 1 << 20;

/// `path` as a `T`, read through [`asv_files::read`] (a regular file of at most `max` bytes);
/// the error reads `path: reason`.
pub fn read<T: DeserializeOwned>(path: &Path, max: u64) -> Result<T, String> {
    let err = |why: String| format!("{}: {why}", path.display());
    let text =
        asv_files::read::read_text(path, max, asv_files::read::Links::Refuse).map_err(err)?;
    serde_json::from_str(&text).map_err(|e| err(e.to_string()))
}

/// Writes `value` to `path` as pretty JSON with a trailing newline, atomically
/// ([`asv_files::write_file`]: 0600, beside a `NAME.partial` that never follows a symlink).
pub fn write(path: &Path, value: &impl Serialize) -> Result<(), WriteError> {
    let fail = |cause| WriteError {
        path: path.to_path_buf(),
        what: "writing",
        cause,
    };
    let mut text = serde_json::to_string_pretty(value).map_err(|e| fail(io::Error::other(e)))?;
    text.push('\n');
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = path.file_name().ok_or_else(|| {
        fail(io::Error::new(
            io::ErrorKind::InvalidInput,
            "not a file name",
        ))
    })?;
    asv_files::write_file(dir, &name.to_string_lossy(), text.as_bytes())
}
