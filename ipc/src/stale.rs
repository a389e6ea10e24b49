//! Runs that died whole: the shared memory of a run whose every process was killed at once
//! (SIGKILL of the supervisor and its children, an OOM kill, a power cut of a VM) has nobody
//! left to remove it, and `/dev/shm` is memory. [`remove_stale_runs`] finds and removes it.
//!
//! A run is stale when all of the following hold:
//! - its prefix is of the form [`unique_prefix`](crate::unique_prefix) makes for the tag;
//! - every file of it belongs to this user (another user's are never touched);
//! - iceoryx2 lists no node of it that is alive, or whose state it cannot tell;
//! - the caller does not name it as live (the supervisor's registry: a pid that is the
//!   process that wrote the entry);
//! - none of its files changed within `min_age`, so a run that is starting up (its files
//!   exist a moment before its first node) is left alone.

use std::collections::BTreeSet;
use std::os::unix::fs::MetadataExt;
use std::path::Path;
use std::time::{Duration, SystemTime};

use crate::error::Result;
use crate::permissions::{prepare_root, SHM_DIR};
use crate::prefix::{parse_unique_prefix, prefix_files};
use crate::session::{cleanup_dead_nodes, list_nodes, NodeStatus};

/// One run removed by [`remove_stale_runs`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StaleRun {
    /// Its prefix (the run id).
    pub prefix: String,
    /// How many files and folders were removed.
    pub files: usize,
}

/// Removes the files of every stale run of `tag` (see the module docs) that `live` does not
/// name; returns the runs removed.
pub fn remove_stale_runs(
    tag: &str,
    min_age: Duration,
    live: &dyn Fn(&str) -> bool,
) -> Result<Vec<StaleRun>> {
    let mut removed = Vec::new();
    for prefix in candidate_prefixes(tag)? {
        if live(&prefix) || !all_nodes_dead(&prefix)? || !untouched_for(&prefix, min_age)? {
            continue;
        }
        // Counted before iceoryx2's own clean-up of the dead nodes removes most of them.
        let files = prefix_files(&prefix)?.len();
        let _ = cleanup_dead_nodes(&prefix);
        crate::prefix::remove_prefix_files(&prefix)?;
        tracing::info!(prefix = %prefix, files, "removed a stale run's files");
        removed.push(StaleRun { prefix, files });
    }
    Ok(removed)
}

/// The run prefixes of `tag` that have files in `/dev/shm` or this user's iceoryx2 root.
fn candidate_prefixes(tag: &str) -> Result<BTreeSet<String>> {
    let root = prepare_root()?;
    let mut found = BTreeSet::new();
    for dir in [Path::new(SHM_DIR), root.as_path(), &root.join("services")] {
        let Ok(entries) = std::fs::read_dir(dir) else {
            continue;
        };
        for e in entries.flatten() {
            let name = e.file_name();
            if let Some(p) = name.to_str().and_then(|n| run_prefix(tag, n)) {
                found.insert(p);
            }
        }
    }
    Ok(found)
}

/// `<tag>_<16 hex>_` at the start of a file name.
fn run_prefix(tag: &str, name: &str) -> Option<String> {
    let len = tag.len() + 1 + 16 + 1;
    name.get(..len).and_then(|p| parse_unique_prefix(tag, p))
}

/// Whether iceoryx2 knows no node of run `prefix` that is alive or of unknown state.
fn all_nodes_dead(prefix: &str) -> Result<bool> {
    Ok(list_nodes(prefix)?
        .iter()
        .all(|n| n.status == NodeStatus::Dead))
}

/// Whether every file of `prefix` is ours and unchanged for `min_age`.
fn untouched_for(prefix: &str, min_age: Duration) -> Result<bool> {
    // SAFETY: geteuid has no preconditions and cannot fail.
    let uid = unsafe { libc::geteuid() };
    let now_ns = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i128);
    for path in prefix_files(prefix)? {
        let Ok(meta) = std::fs::symlink_metadata(&path) else {
            continue; // removed meanwhile
        };
        if meta.uid() != uid {
            return Ok(false);
        }
        let ns = |s: i64, n: i64| i128::from(s) * 1_000_000_000 + i128::from(n);
        let changed = ns(meta.mtime(), meta.mtime_nsec()).max(ns(meta.ctime(), meta.ctime_nsec()));
        if now_ns - changed < min_age.as_nanos() as i128 {
            return Ok(false);
        }
    }
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_names_that_start_with_a_run_id_of_the_tag_count() {
        let id = "asv_0123456789abcdef_";
        assert_eq!(
            run_prefix("asv", &format!("{id}9204dd_node.0_10_0.global_mgmt")).as_deref(),
            Some(id)
        );
        assert_eq!(run_prefix("asv", id).as_deref(), Some(id));
        for other in [
            "asv_0123456789abcdeg_x",
            "asv_0123456789abcde_xx",
            "test_0123456789abcdef_x",
            "asv",
            "ix2-0",
        ] {
            assert_eq!(run_prefix("asv", other), None, "{other}");
        }
    }
}
