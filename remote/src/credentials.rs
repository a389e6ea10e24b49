//! The credentials file: `user:password` lines, zenoh's `dictionary_file` format. It is a
//! secret, so it is refused unless only its owner (us) can read or change it.

use std::io::Read;
use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};

/// Largest credentials file, bytes.
pub const MAX_CREDENTIALS_LEN: u64 = 64 * 1024;

/// A refused file: `FILE: reason`.
#[derive(Debug, thiserror::Error)]
#[error("{}: {reason}", path.display())]
pub struct CredentialsError {
    pub path: PathBuf,
    pub reason: String,
}

/// The checked file and its first entry (what this side presents).
#[derive(Clone, PartialEq, Eq)]
pub struct Credentials {
    /// The file, as given (zenoh reads it again as the vessel's dictionary).
    pub path: PathBuf,
    pub user: String,
    pub password: String,
}

impl std::fmt::Debug for Credentials {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Credentials")
            .field("path", &self.path)
            .field("user", &self.user)
            .finish_non_exhaustive()
    }
}

/// Reads and checks `path`: a regular file (no symlink followed, no FIFO waited on), owned
/// by the effective uid, no group/other permission bits, at most 64 KiB, and every
/// non-blank line `user:password` with both parts non-empty (as zenoh parses it: trimmed).
pub fn load(path: &Path) -> Result<Credentials, CredentialsError> {
    let bad = |reason: String| CredentialsError {
        path: path.to_owned(),
        reason,
    };
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK | libc::O_CLOEXEC)
        .open(path)
        .map_err(|e| match e.raw_os_error() {
            Some(libc::ELOOP) => bad("is a symbolic link; give the file itself".into()),
            _ => bad(format!("cannot open: {e}")),
        })?;
    let meta = file
        .metadata()
        .map_err(|e| bad(format!("cannot stat: {e}")))?;
    if !meta.file_type().is_file() {
        return Err(bad("not a regular file".into()));
    }
    // SAFETY: geteuid has no preconditions.
    let euid = unsafe { libc::geteuid() };
    if meta.uid() != euid {
        return Err(bad(format!(
            "owned by uid {}, not by this user (uid {euid})",
            meta.uid()
        )));
    }
    if meta.mode() & 0o077 != 0 {
        return Err(bad(format!(
            "mode {:04o} lets others read or change it; chmod 600 it",
            meta.mode() & 0o7777
        )));
    }
    if meta.len() > MAX_CREDENTIALS_LEN {
        return Err(bad(format!("larger than {MAX_CREDENTIALS_LEN} bytes")));
    }
    let mut text = String::new();
    file.by_ref()
        .take(MAX_CREDENTIALS_LEN + 1)
        .read_to_string(&mut text)
        .map_err(|e| bad(format!("cannot read as UTF-8 text: {e}")))?;
    if text.len() as u64 > MAX_CREDENTIALS_LEN {
        return Err(bad(format!("larger than {MAX_CREDENTIALS_LEN} bytes")));
    }
    let (user, password) = parse(&text).map_err(bad)?;
    Ok(Credentials {
        path: path.to_owned(),
        user,
        password,
    })
}

/// The first entry of a dictionary, after checking every line.
fn parse(text: &str) -> Result<(String, String), String> {
    let mut first = None;
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let entry = line
            .split_once(':')
            .map(|(u, p)| (u.trim(), p.trim()))
            .filter(|(u, p)| !u.is_empty() && !p.is_empty())
            .ok_or_else(|| format!("line {}: expected user:password", n + 1))?;
        first.get_or_insert((entry.0.to_owned(), entry.1.to_owned()));
    }
    first.ok_or_else(|| "holds no user:password line".to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_are_parsed_as_zenoh_does() {
        assert_eq!(
            parse("\n alice : s3cret \nbob:pw\n"),
            Ok(("alice".into(), "s3cret".into()))
        );
        assert!(parse("").is_err());
        assert!(parse("\n\n").is_err());
        assert!(parse("alice").is_err());
        assert!(parse("alice:").is_err());
        assert!(parse(":pw").is_err());
        assert!(parse("alice:pw\ngarbage\n").is_err());
    }
}
