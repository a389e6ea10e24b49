//! Opening the files a user or a run folder hands us (a scenario, a study spec, a run folder's
//! `log.csv`, `timing.csv` and JSON files) in one way, so that no input can block or exhaust
//! a process: opened
//! without waiting (a FIFO nobody writes to would block `open` for good), examined with fstat
//! (what was opened, not the name) and taken only if it is a regular file; a run folder's
//! files also never through a symbolic link, since a run never writes one.

use std::fs::{File, OpenOptions};
use std::io::{self, Read};
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::Path;

/// What to do with a symbolic link at the path itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Links {
    /// A file the user names (a spec): a link to a regular file is fine.
    Follow,
    /// A file of a run folder: `asv` writes none as a link, so a link is not the run's.
    Refuse,
}

/// Opens `path` for reading: a regular file only, never waiting, never through a symbolic
/// link with [`Links::Refuse`]. The error is the reason alone (`not a regular file (a named
/// pipe)`), of kind `NotFound` when there is no such file.
pub fn open_regular(path: &Path, links: Links) -> io::Result<File> {
    let mut flags = libc::O_NONBLOCK | libc::O_CLOEXEC;
    if links == Links::Refuse {
        flags |= libc::O_NOFOLLOW;
    }
    let file = OpenOptions::new()
        .read(true)
        .custom_flags(flags)
        .open(path)
        .map_err(|e| match e.raw_os_error() {
            Some(libc::ELOOP) if links == Links::Refuse => io::Error::new(
                io::ErrorKind::InvalidInput,
                "not a regular file (a symbolic link, not followed)",
            ),
            _ => e,
        })?;
    let kind = file.metadata()?.file_type();
    if kind.is_file() {
        return Ok(file);
    }
    let what = if kind.is_dir() {
        "a folder"
    } else if kind.is_fifo() {
        "a named pipe"
    } else if kind.is_char_device() {
        "a character device"
    } else if kind.is_block_device() {
        "a block device"
    } else if kind.is_socket() {
        "a socket"
    } else {
        "something else"
    };
    Err(io::Error::new(
        io::ErrorKind::InvalidInput,
        format!("not a regular file ({what})"),
    ))
}

/// Reads a text file opened by [`open_regular`] of at most `max` bytes; the error is the
/// reason alone.
pub fn read_text(path: &Path, max: u64, links: Links) -> Result<String, String> {
    let file = open_regular(path, links).map_err(|e| e.to_string())?;
    read_bounded(file, max).map_err(|e| e.to_string())
}

/// The whole of `file` as UTF-8 text, if it has at most `max` bytes (never more is read).
/// Too long is `FileTooLarge` (`larger than N bytes`), not text is `InvalidData` (`not UTF-8
/// text (invalid byte at offset N)`).
pub fn read_bounded(file: File, max: u64) -> io::Result<String> {
    let mut bytes = Vec::new();
    file.take(max + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max {
        return Err(io::Error::new(
            io::ErrorKind::FileTooLarge,
            format!("larger than {max} bytes"),
        ));
    }
    String::from_utf8(bytes).map_err(|e| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!(
                "not UTF-8 text (invalid byte at offset {})",
                e.utf8_error().valid_up_to()
            ),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mkfifo(path: &Path) {
        use std::os::unix::ffi::OsStrExt;
        let c = std::ffi::CString::new(path.as_os_str().as_bytes()).expect("no NUL");
        // SAFETY: `c` is a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0, "mkfifo");
    }

    #[test]
    fn only_regular_files_open_and_links_only_when_followed() {
        let tmp = tempfile::tempdir().expect("temp dir");
        let file = tmp.path().join("log.csv");
        std::fs::write(&file, "a\n").expect("writing");
        let fifo = tmp.path().join("fifo");
        mkfifo(&fifo);
        let link = tmp.path().join("link");
        std::os::unix::fs::symlink(&file, &link).expect("symlink");
        let reason = |p: &Path, l| open_regular(p, l).expect_err("refused").to_string();
        assert_eq!(
            reason(&fifo, Links::Follow),
            "not a regular file (a named pipe)"
        );
        assert_eq!(
            reason(tmp.path(), Links::Follow),
            "not a regular file (a folder)"
        );
        assert_eq!(
            reason(&link, Links::Refuse),
            "not a regular file (a symbolic link, not followed)"
        );
        assert_eq!(read_text(&link, 2, Links::Follow).as_deref(), Ok("a\n"));
        assert_eq!(
            read_text(&file, 1, Links::Refuse),
            Err("larger than 1 bytes".into())
        );
        std::fs::write(&file, b"ab\xffc").expect("writing");
        assert_eq!(
            read_text(&file, 10, Links::Refuse),
            Err("not UTF-8 text (invalid byte at offset 2)".into())
        );
        let missing = open_regular(&tmp.path().join("none"), Links::Refuse).expect_err("none");
        assert_eq!(missing.kind(), io::ErrorKind::NotFound);
    }
}
