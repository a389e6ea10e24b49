//! Reading our CSV files line by line, each line bounded, every fault named by its line.

use std::io::{self, BufRead, Read};

/// Why `log.csv` could not be read back.
#[derive(Debug, thiserror::Error)]
pub enum LogReadError {
    /// The file could not be read (or is not UTF-8).
    #[error("reading: {0}")]
    Io(io::Error),
    /// A line is not what the writer writes.
    #[error("line {line}: {reason}")]
    Line {
        /// 1-based line number (the header is line 1).
        line: u64,
        /// What is wrong.
        reason: String,
    },
}

/// Reads the next line of `input` into `buf`, without its newline: at most `max` bytes (a
/// longer one is a fault of that line, read no further); `line` counts the lines read.
/// `Ok(None)` at the end of the input.
pub(crate) fn read_line<'b>(
    input: &mut impl BufRead,
    buf: &'b mut Vec<u8>,
    max: usize,
    line: &mut u64,
) -> Result<Option<&'b str>, LogReadError> {
    buf.clear();
    let n = input
        .take(max as u64 + 1)
        .read_until(b'\n', buf)
        .map_err(LogReadError::Io)?;
    if n == 0 {
        return Ok(None);
    }
    *line += 1;
    let fault = |reason: String| LogReadError::Line {
        line: *line,
        reason,
    };
    if buf.last() == Some(&b'\n') {
        buf.pop();
    } else if n > max {
        return Err(fault(format!("longer than {max} bytes")));
    }
    std::str::from_utf8(buf)
        .map(Some)
        .map_err(|_| fault("not UTF-8 text".into()))
}
