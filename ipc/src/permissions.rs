//! Keeping a run's files to the user who started it.
//!
//! iceoryx2 0.10 (without its `dev_permissions` feature) creates its files owner-only, with
//! three exceptions this module closes:
//!
//! - every user shares the root `/tmp/iceoryx2/`, which the first user to run creates (0750),
//!   so nobody else can run afterwards: each user gets [`iceoryx2_root`], `/dev/shm/ix2-<uid>/`
//!   (0700, refused if it is a symlink or someone else's);
//! - its folders are 0750: `services/` and `nodes/` are created 0700 before iceoryx2 looks for
//!   them, and each node's own folder is tightened once the node exists;
//! - a run's `…global_mgmt` segment in `/dev/shm` (its node counter) is made 0666 with
//!   `fchmod`, and another user writing into it makes every later node of the run (restarts,
//!   swaps) fail: it is created 0600 before iceoryx2 would create it, and checked (ours,
//!   0600) once the node exists. `fchmod` ignores the umask, so [`owner_only_umask`] cannot
//!   do this; it covers whatever is created by mode.

use std::fs::{DirBuilder, File, OpenOptions};
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

use crate::error::{IpcError, Result};

/// Where POSIX shared memory lives on Linux.
pub(crate) const SHM_DIR: &str = "/dev/shm";

/// iceoryx2's folders under the root (its defaults, `global.service.directory` and
/// `global.node.directory`).
const ROOT_SUBDIRS: [&str; 2] = ["services", "nodes"];

/// The effective uid, which owns everything the process creates.
fn euid() -> u32 {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() }
}

/// Sets the process umask to 0o077, so that nothing this process creates by mode (rather
/// than by an explicit `chmod`) is readable by group or others. Call first thing in `main`.
pub fn owner_only_umask() {
    // SAFETY: umask has no preconditions and cannot fail.
    unsafe { libc::umask(0o077) };
}

/// This user's iceoryx2 root, `/dev/shm/ix2-<uid>/`. Fixed rather than under `$TMPDIR`:
/// listener sockets live in it and their paths must stay under 108 bytes (see
/// [`MAX_PREFIX_LEN`](crate::MAX_PREFIX_LEN)). On tmpfs because iceoryx2 fsyncs every
/// static file it writes (service configs, node details, port and service tags: about 100
/// per run, two dozen on each process's start-up path); on a disk-backed `/tmp` those took
/// 3.8 ms each (median, loaded host) and most of the start-up's connection phase, on tmpfs
/// they are free.
pub fn iceoryx2_root() -> PathBuf {
    PathBuf::from(format!("/dev/shm/ix2-{}/", euid()))
}

/// Creates `path` (mode 0700) if missing, then checks that it is a real directory (not a
/// symlink), owned by us and closed to group and others. Anything else is refused rather than
/// repaired: it is not ours to change, or someone has had the chance to put files in it.
/// `path` may end in `/` (as [`iceoryx2_root`] does): the checks look at it without, since a
/// trailing slash makes `lstat` follow a symlink in the last component.
pub fn ensure_private_dir(path: &Path) -> Result<()> {
    let unsafe_dir = |reason: String| IpcError::UnsafePath {
        path: path.to_owned(),
        reason,
    };
    // `components` drops trailing slashes and `.`s: the last component is the name itself.
    let plain: PathBuf = path.components().collect();
    match DirBuilder::new().mode(0o700).create(&plain) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(source) => {
            return Err(IpcError::Io {
                op: "create dir",
                path: path.to_owned(),
                source,
            })
        }
    }
    let meta = std::fs::symlink_metadata(&plain).map_err(|source| IpcError::Io {
        op: "stat",
        path: path.to_owned(),
        source,
    })?;
    if meta.file_type().is_symlink() {
        return Err(unsafe_dir("is a symlink".into()));
    }
    if !meta.is_dir() {
        return Err(unsafe_dir("is not a directory".into()));
    }
    if meta.uid() != euid() {
        return Err(unsafe_dir(format!(
            "belongs to uid {}, not to us (uid {})",
            meta.uid(),
            euid()
        )));
    }
    let mode = meta.mode() & 0o7777;
    if mode & 0o077 != 0 {
        return Err(unsafe_dir(format!(
            "is open to group or others (mode {mode:o}); expected 700"
        )));
    }
    Ok(())
}

/// The iceoryx2 root of this user, created with its `services/` and `nodes/` folders, all
/// private (see [`ensure_private_dir`]).
pub(crate) fn prepare_root() -> Result<PathBuf> {
    let root = iceoryx2_root();
    ensure_private_dir(&root)?;
    for sub in ROOT_SUBDIRS {
        ensure_private_dir(&root.join(sub))?;
    }
    Ok(root)
}

/// The name iceoryx2 0.10.0 gives a run's node counter in `/dev/shm`, after the prefix: the
/// SHA-1 of its type name, `_node`, its version and `.global_mgmt`.
const GLOBAL_MGMT_NAME: &str = "9204dd183d1c4d8e1ff592a30766ffa6765aa8b5_node.0_10_0.global_mgmt";
/// The segment's header: iceoryx2's version 0.10.0 as `major << 32 | minor << 16 | patch`.
const GLOBAL_MGMT_VERSION: u64 = 10 << 16;
/// The segment's size: that version (u64), then the node counter (u32), padded to 8 bytes.
const GLOBAL_MGMT_SIZE: u64 = 16;

/// Creates run `prefix`'s node-counter segment 0600, as iceoryx2 0.10.0 lays it out, before
/// iceoryx2 would create it 0666: iceoryx2 then opens ours, and no other user ever gets a
/// chance to open it (closing it afterwards, as [`tighten_after_node_creation`] also does,
/// leaves a moment in which they could). A segment that exists already is left to that
/// check. Should iceoryx2's name or layout change, iceoryx2 creates its own beside ours
/// (the ipc tests catch that: a run has one such segment).
pub(crate) fn precreate_global_mgmt(prefix: &str) -> Result<()> {
    use std::os::unix::fs::FileExt;
    let path = Path::new(SHM_DIR).join(format!("{prefix}{GLOBAL_MGMT_NAME}"));
    let io = |op: &'static str| {
        let path = path.clone();
        move |source: std::io::Error| IpcError::Io { op, path, source }
    };
    let file = match OpenOptions::new()
        .read(true)
        .write(true)
        .create_new(true)
        .mode(0o600)
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
        .open(&path)
    {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => return Ok(()),
        Err(e) => return Err(io("create")(e)),
    };
    file.set_len(GLOBAL_MGMT_SIZE).map_err(io("truncate"))?;
    file.write_all_at(&GLOBAL_MGMT_VERSION.to_ne_bytes(), 0)
        .map_err(io("write"))?;
    Ok(())
}

/// Closes what iceoryx2 left open once a node of run `prefix` exists: the run's
/// `…global_mgmt` segment (0666 → 0600; refused if another user owns it) and the per-node
/// folders under `nodes/` (0750 → 0700).
pub(crate) fn tighten_after_node_creation(prefix: &str, root: &Path) -> Result<()> {
    for path in read_dir_or_empty(Path::new(SHM_DIR))? {
        let ours = path
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.starts_with(prefix) && n.ends_with(".global_mgmt"));
        if ours {
            restrict_file(&path, 0o600)?;
        }
    }
    for dir in read_dir_or_empty(&root.join("nodes"))? {
        // Node folders are created by our processes inside our private root; a folder that
        // vanished meanwhile (its node was dropped) is fine.
        if let Ok(meta) = std::fs::symlink_metadata(&dir) {
            if meta.is_dir() && meta.uid() == euid() && meta.mode() & 0o077 != 0 {
                let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
            }
        }
    }
    Ok(())
}

/// Opens `path` without following a symlink, refuses it unless it is our regular file, and
/// drops any group/other permission bits (`fchmod` on the opened file, so the check and the
/// change concern the same file).
fn restrict_file(path: &Path, mode: u32) -> Result<()> {
    let io = |op: &'static str| {
        move |source: std::io::Error| IpcError::Io {
            op,
            path: path.to_owned(),
            source,
        }
    };
    let file: File = match OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK)
        .open(path)
    {
        Ok(f) => f,
        // Removed meanwhile (the run ended): nothing to close.
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        // Not readable by us: another user's file that is closed to us too (iceoryx2 could
        // not have opened it either), or ours while its creator still initialises it (0200).
        Err(e) if e.kind() == std::io::ErrorKind::PermissionDenied => return Ok(()),
        Err(e) => return Err(io("open")(e)),
    };
    let meta = file.metadata().map_err(io("stat"))?;
    if !meta.is_file() || meta.uid() != euid() {
        return Err(IpcError::UnsafePath {
            path: path.to_owned(),
            reason: format!(
                "belongs to uid {}, not to us (uid {}); another user has taken this run's name",
                meta.uid(),
                euid()
            ),
        });
    }
    if meta.mode() & 0o077 != 0 {
        file.set_permissions(std::fs::Permissions::from_mode(mode))
            .map_err(io("chmod"))?;
    }
    Ok(())
}

/// The entries of `dir`; none if it does not exist.
pub(crate) fn read_dir_or_empty(dir: &Path) -> Result<Vec<PathBuf>> {
    match std::fs::read_dir(dir) {
        Ok(entries) => Ok(entries.filter_map(|e| e.ok()).map(|e| e.path()).collect()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(source) => Err(IpcError::Io {
            op: "read dir",
            path: dir.to_owned(),
            source,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!(
            "asv-ipc-perm-{}-{}",
            std::process::id(),
            crate::unique_prefix(name)
        ));
        ensure_private_dir(&d).expect("scratch dir");
        d
    }

    #[test]
    fn private_dirs_are_created_0700_and_unsafe_ones_refused() {
        let base = scratch("dirs");
        let fresh = base.join("fresh");
        ensure_private_dir(&fresh).expect("created");
        let mode = std::fs::metadata(&fresh).expect("stat").mode() & 0o7777;
        assert_eq!(mode, 0o700);
        ensure_private_dir(&fresh).expect("an existing private dir is fine");

        let link = base.join("link");
        std::os::unix::fs::symlink(&fresh, &link).expect("symlink");
        let e = ensure_private_dir(&link).expect_err("symlink refused");
        assert_eq!(e.to_string(), format!("{}: is a symlink", link.display()));

        let open = base.join("open");
        std::fs::create_dir(&open).expect("mkdir");
        std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o777)).expect("chmod");
        let e = ensure_private_dir(&open).expect_err("world-writable refused");
        assert_eq!(
            e.to_string(),
            format!(
                "{}: is open to group or others (mode 777); expected 700",
                open.display()
            )
        );

        let file = base.join("file");
        std::fs::write(&file, b"x").expect("write");
        let e = ensure_private_dir(&file).expect_err("file refused");
        assert_eq!(
            e.to_string(),
            format!("{}: is not a directory", file.display())
        );
        std::fs::remove_dir_all(&base).expect("clean up");
    }

    #[test]
    fn a_symlink_is_refused_with_or_without_a_trailing_slash() {
        // A trailing slash (or `/.`) makes lstat and mkdir resolve the last component, so a
        // symlink to a private folder of ours would pass every check as that folder.
        let base = scratch("slash");
        let target = base.join("target");
        ensure_private_dir(&target).expect("created");
        let link = base.join("link");
        std::os::unix::fs::symlink(&target, &link).expect("symlink");
        let text = link.display().to_string();
        for given in [
            text.clone(),
            format!("{text}/"),
            format!("{text}//"),
            format!("{text}/."),
        ] {
            let e = ensure_private_dir(Path::new(&given))
                .expect_err(&format!("{given}: a symlink is refused"));
            assert_eq!(e.to_string(), format!("{given}: is a symlink"));
        }
        assert_eq!(
            std::fs::read_dir(&target).expect("target").count(),
            0,
            "nothing created through the symlink"
        );
        ensure_private_dir(Path::new(&format!("{}/", target.display())))
            .expect("a real private folder with a trailing slash is fine");
        std::fs::remove_dir_all(&base).expect("clean up");
    }

    #[test]
    fn restricting_a_file_drops_group_and_other_bits_but_not_through_symlinks() {
        let base = scratch("files");
        let f = base.join("seg");
        std::fs::write(&f, b"x").expect("write");
        std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o666)).expect("chmod");
        let link = base.join("seg-link");
        std::os::unix::fs::symlink(&f, &link).expect("symlink");
        assert!(
            restrict_file(&link, 0o600).is_err(),
            "a symlink is not followed"
        );
        assert_eq!(std::fs::metadata(&f).expect("stat").mode() & 0o777, 0o666);
        restrict_file(&f, 0o600).expect("restricted");
        assert_eq!(std::fs::metadata(&f).expect("stat").mode() & 0o777, 0o600);
        restrict_file(&base.join("gone"), 0o600).expect("a vanished file is no error");
        std::fs::remove_dir_all(&base).expect("clean up");
    }
}
