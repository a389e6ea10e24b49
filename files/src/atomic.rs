//! Writing a folder's file atomically: the whole content under `NAME.partial` (created new,
//! 0600, never through an existing file or symlink), then renamed over `NAME` (which replaces
//! a symlink, not its target). Every file of a run folder is written this way.

use std::fs::{self, File, OpenOptions};
use std::io::{self, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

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
pub fn write_err<'a>(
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
pub fn partial_path(dir: &Path, name: &str) -> PathBuf {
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

/// Replaces `path` with `content`, for a file rewritten while others read it (a session's
/// registry entry, the bridge's counters): written whole under a name of this writer's own
/// (`.NAME.PID.N.tmp`: new, 0600, never through a symlink; two writers never share one, and a
/// writer killed mid-write blocks no later one), synced, then renamed over `path`, so a reader
/// sees the old content or the new. The temporary file is removed when any step fails.
pub fn replace_file(path: &Path, content: &[u8]) -> Result<(), WriteError> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let fail = |what, cause| WriteError {
        path: path.to_path_buf(),
        what,
        cause,
    };
    let name = path.file_name().ok_or_else(|| {
        fail(
            "replacing",
            io::Error::new(io::ErrorKind::InvalidInput, "not a file name"),
        )
    })?;
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(
        ".{}.{}.tmp",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let tmp = path.with_file_name(tmp_name);
    let written = OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
        .open(&tmp)
        .and_then(|mut f| f.write_all(content).and_then(|()| f.sync_all()))
        .and_then(|()| fs::rename(&tmp, path));
    if let Err(cause) = written {
        let _ = fs::remove_file(&tmp);
        return Err(fail("replacing", cause));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    #[test]
    fn a_replaced_file_is_private_whole_and_leaves_nothing_beside_it() {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("stats.json");
        replace_file(&p, b"one").expect("write");
        replace_file(&p, b"two").expect("rewrite");
        assert_eq!(fs::read(&p).expect("read"), b"two");
        let mode = fs::metadata(&p).expect("stat").permissions().mode();
        assert_eq!(mode & 0o777, 0o600);
        assert_eq!(fs::read_dir(dir.path()).expect("ls").count(), 1);
    }

    #[test]
    fn a_folder_file_is_written_once_and_never_through_a_link() {
        let dir = tempfile::tempdir().expect("tempdir");
        let elsewhere = tempfile::tempdir().expect("tempdir");
        let target = elsewhere.path().join("victim");
        std::os::unix::fs::symlink(&target, dir.path().join("log.csv.partial")).expect("link");
        let e = write_file(dir.path(), "log.csv", b"x").expect_err("a planted link is refused");
        assert_eq!(e.what, "creating", "{e}");
        assert!(!target.exists(), "nothing written through the link");
        write_file(dir.path(), "run.json", b"{}").expect("written");
        let mode = fs::metadata(dir.path().join("run.json"))
            .expect("stat")
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600);
    }
}
