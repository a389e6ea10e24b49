//! Reading one of the folder's JSON files back: bounded, never through a symlink, the error
//! naming the file.

use std::path::Path;

use serde::de::DeserializeOwned;

/// The largest summary file read back (`replay.json`, `summary.json`, `tune.json`), bytes:
/// each is a few kB.
pub const MAX_SUMMARY_BYTES: u64 = 1 << 20;

/// `path` as a `T`, read through [`asv_node::input`] (a regular file of at most `max` bytes);
/// the error reads `path: reason`.
pub fn read<T: DeserializeOwned>(path: &Path, max: u64) -> Result<T, String> {
    let err = |why: String| format!("{}: {why}", path.display());
    let text =
        asv_node::input::read_text(path, max, asv_node::input::Links::Refuse).map_err(err)?;
    serde_json::from_str(&text).map_err(|e| err(e.to_string()))
}
