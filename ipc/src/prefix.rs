//! Run prefixes and the files iceoryx2 leaves behind.
//!
//! ## Where iceoryx2 0.10 puts its files (Linux, root `/dev/shm/ix2-<uid>/`)
//!
//! The root is per user ([`iceoryx2_root`](crate::iceoryx2_root); iceoryx2's default is a
//! shared `/tmp/iceoryx2/`). Every name starts with the run prefix `P` (for example
//! `asv_1a2b3c4d5e6f7a8b_`); `<root>` below is the root:
//!
//! | where | what |
//! | --- | --- |
//! | `/dev/shm/P<hash>_<id>.data` | a publisher's sample pool |
//! | `/dev/shm/P<hash>_<id>.dynamic` | a service's dynamic config (who is connected) |
//! | `/dev/shm/P<hash>_<id>_<id>.connection` | one publisher -> subscriber queue |
//! | `/dev/shm/P<hash>_<id>.event_mgmt` | a listener's event bit set |
//! | `/dev/shm/P<hash>_node.0_10_0.global_mgmt` | the run's node counter (created 0600 by `Session::open`): **never removed by iceoryx2** |
//! | `<root>/P<id>.event` | a listener's unix datagram socket (wake-ups) |
//! | `<root>/services/P<hash>.service` | a service's static config |
//! | `<root>/nodes/P<node id>.node_monitor*` | a node's liveness lock |
//! | `<root>/nodes/<node id>/P*.{details,service_tag,port_tag}` | a node's bookkeeping |
//!
//! A clean shutdown removes all of it except the `global_mgmt` segment; a killed process
//! leaves everything until a peer cleans its dead node. [`remove_prefix_files`] removes it
//! all, once no process of the run is left.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{IpcError, Result};
use crate::permissions::{prepare_root, read_dir_or_empty, SHM_DIR};

/// Longest accepted prefix (including the trailing `_`): listeners are unix sockets at
/// `<root>/<prefix><39 digits>.event`, socket paths are limited to 107 bytes, and the root
/// `/dev/shm/ix2-<uid>/` takes up to 24 of them (26 allowed): 107 - 26 - 39 - 6.
pub const MAX_PREFIX_LEN: usize = 36;

/// Checks a run prefix: 1..=36 characters of `[A-Za-z0-9_-]`, trailing `_` included or not.
/// The prefix is the start of every iceoryx2 file of the run, so two runs whose prefixes are
/// prefixes of each other would see each other's files: use [`unique_prefix`].
pub fn validate_prefix(prefix: &str) -> Result<()> {
    normalize_prefix(prefix).map(|_| ())
}

/// The prefix as iceoryx2 gets it: validated, with a trailing `_`.
pub(crate) fn normalize_prefix(prefix: &str) -> Result<String> {
    let bad = |reason: &str| IpcError::InvalidName {
        what: "prefix",
        value: prefix.to_owned(),
        reason: reason.to_owned(),
    };
    if prefix.is_empty() {
        return Err(bad("must not be empty"));
    }
    if !prefix
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
    {
        return Err(bad("only ASCII letters, digits, '_' and '-' are allowed"));
    }
    let mut p = prefix.to_owned();
    if !p.ends_with('_') {
        p.push('_');
    }
    if p.len() > MAX_PREFIX_LEN {
        return Err(bad(&format!("longer than {MAX_PREFIX_LEN} characters")));
    }
    Ok(p)
}

/// A fresh run prefix `"<tag>_<16 hex>_"` (tag: e.g. `"asv"`), unique per call on the
/// machine (pid, both clocks and a counter mixed), so concurrent runs and tests never share
/// files.
pub fn unique_prefix(tag: &str) -> String {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let wall = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    let mut x = wall
        ^ crate::monotonic_ns().rotate_left(17)
        ^ (u64::from(std::process::id()) << 40)
        ^ COUNTER
            .fetch_add(1, Ordering::Relaxed)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15);
    // splitmix64 finaliser: spreads every input bit over the output.
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^= x >> 31;
    let tag: String = tag
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || *c == '-')
        .take(MAX_PREFIX_LEN - 18)
        .collect();
    format!("{tag}_{x:016x}_")
}

/// `id` normalised (trailing `_`), if it is of the form [`unique_prefix`]`(tag)` returns:
/// `<tag>_<16 lowercase hex>_`, the last `_` optional. For run ids typed by users, so that
/// nothing else ever reaches iceoryx2 or the file system.
pub fn parse_unique_prefix(tag: &str, id: &str) -> Option<String> {
    let rest = id.strip_prefix(tag)?.strip_prefix('_')?;
    let hex = rest.strip_suffix('_').unwrap_or(rest);
    let ok = hex.len() == 16
        && hex
            .bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b));
    ok.then(|| format!("{tag}_{hex}_"))
}

/// Every file and directory of run `prefix` under `/dev/shm` and this user's iceoryx2 root
/// ([`iceoryx2_root`](crate::iceoryx2_root)), as [`remove_prefix_files`] would remove them. For tests and
/// diagnostics ("did the run leave anything behind?").
pub fn prefix_files(prefix: &str) -> Result<Vec<PathBuf>> {
    let prefix = normalize_prefix(prefix)?;
    // Never look (or, for the caller, remove) through a root that is not safely ours.
    let root = prepare_root()?;
    let mut out = Vec::new();
    collect_prefixed(Path::new(SHM_DIR), &prefix, &mut out)?;
    collect_prefixed(&root, &prefix, &mut out)?;
    collect_prefixed(&root.join("services"), &prefix, &mut out)?;
    let nodes = root.join("nodes");
    collect_prefixed(&nodes, &prefix, &mut out)?;
    // Per-node directories are named by node id; they belong to the run if they hold
    // prefixed files.
    for dir in read_dir_or_empty(&nodes)? {
        if dir.is_dir() {
            let before = out.len();
            collect_prefixed(&dir, &prefix, &mut out)?;
            if out.len() > before {
                out.push(dir);
            }
        }
    }
    Ok(out)
}

/// Removes every iceoryx2 file of run `prefix` (see the module docs for the list) and the
/// per-node directories that become empty; returns how many entries were removed.
///
/// Call it only when no process of the run is left (after the last `Session` is dropped
/// and the children have exited): live peers would lose their shared memory. Entries that
/// vanish concurrently are not errors.
pub fn remove_prefix_files(prefix: &str) -> Result<usize> {
    let mut removed = 0;
    for path in prefix_files(prefix)? {
        let result = if path.is_dir() {
            std::fs::remove_dir(&path)
        } else {
            std::fs::remove_file(&path)
        };
        match result {
            Ok(()) => removed += 1,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            // A node directory a live process of another run still writes to is not ours
            // to remove; anything else is a real failure.
            Err(e) if path.is_dir() && e.kind() == std::io::ErrorKind::DirectoryNotEmpty => {}
            Err(source) => {
                return Err(IpcError::Io {
                    op: "remove",
                    path,
                    source,
                })
            }
        }
    }
    Ok(removed)
}

fn collect_prefixed(dir: &Path, prefix: &str, out: &mut Vec<PathBuf>) -> Result<()> {
    for path in read_dir_or_empty(dir)? {
        let ours = path
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.starts_with(prefix));
        if ours && !path.is_dir() {
            out.push(path);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefixes_are_validated_and_normalised() {
        assert_eq!(normalize_prefix("asv_x").expect("ok"), "asv_x_");
        assert_eq!(normalize_prefix("asv_x_").expect("ok"), "asv_x_");
        assert!(validate_prefix("").is_err());
        assert!(validate_prefix("a/b").is_err());
        assert!(validate_prefix("a.b").is_err());
        assert!(validate_prefix(&"a".repeat(MAX_PREFIX_LEN - 1)).is_ok());
        assert!(validate_prefix(&"a".repeat(MAX_PREFIX_LEN)).is_err());
        let a = unique_prefix("asv");
        let b = unique_prefix("asv");
        assert_ne!(a, b);
        assert!(a.starts_with("asv_") && a.ends_with('_') && a.len() == 21);
        validate_prefix(&a).expect("unique prefixes are valid");
        validate_prefix(&unique_prefix(&"t".repeat(60))).expect("long tags are cut");
    }

    #[test]
    fn run_ids_are_exactly_what_unique_prefix_makes() {
        let p = unique_prefix("asv");
        assert_eq!(parse_unique_prefix("asv", &p).as_deref(), Some(p.as_str()));
        let bare = p.trim_end_matches('_');
        assert_eq!(
            parse_unique_prefix("asv", bare).as_deref(),
            Some(p.as_str())
        );
        for bad in [
            "",
            "asv",
            "asv_",
            "../../etc",
            "asv_0123456789abcde_",
            "asv_0123456789abcdef0_",
            "asv_0123456789ABCDEF_",
            "asv_0123456789abcdef__",
            "asv_0123456789abcdeg_",
            "xsv_0123456789abcdef_",
            "asv_0123456789abcdef_/x",
        ] {
            assert_eq!(parse_unique_prefix("asv", bad), None, "{bad:?}");
        }
    }
}
