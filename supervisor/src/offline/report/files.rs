//! Opening a run folder's files for the figures: an optional file may be missing, a FIFO,
//! folder or link is refused, and a bad line names its file and line.

use std::fs;
use std::io;
use std::path::Path;

use super::ReportError;
use asv_run_folder::record::LogReadError;

/// Opens `path`, or `None` when it does not exist (an optional file of a run folder); a
/// FIFO, folder or link is refused ([`asv_files::read::open_regular`]).
pub(super) fn open_optional(path: &Path) -> Result<Option<fs::File>, ReportError> {
    match open_run_file(path) {
        Ok(f) => Ok(Some(f)),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(None),
        Err(source) => Err(ReportError::Read {
            path: path.to_path_buf(),
            source,
        }),
    }
}

pub(super) fn open_run_file(path: &Path) -> io::Result<fs::File> {
    asv_files::read::open_regular(path, asv_files::read::Links::Refuse)
}

/// A fault reading `path` (`log.csv` or `timing.csv`), naming the file and the line.
pub(super) fn line_error(path: &Path, e: LogReadError) -> ReportError {
    match e {
        LogReadError::Io(source) => ReportError::Read {
            path: path.to_path_buf(),
            source,
        },
        LogReadError::Line { line, reason } => ReportError::Log {
            path: path.to_path_buf(),
            line,
            reason,
        },
    }
}
