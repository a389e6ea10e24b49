//! Reading `log.csv` back: one row at a time (bounded memory whatever its length), every
//! number exactly as written (shortest round-trip floats parse back bit for bit), every fault
//! named by line and column.

use std::io::{self, BufRead};

use super::column::{Column, LOG_HEADER};
use super::lines::read_line;
use super::lines::LogReadError;
use super::tick::{ControllerLabel, TickRecord};

/// One row of `log.csv` as read: its numbers and the `controller` column's text, which is
/// kept as written so that a log of any controller (not only the built-in kinds) reads.
#[derive(Debug, Clone, PartialEq)]
pub struct LogRow {
    /// Tick `k`.
    pub tick: u64,
    /// The numeric columns by [`Column::index`]; `tick` again as f64, for plotting.
    numbers: [f64; Column::NUMERIC],
    /// The `controller` column, e.g. `pid#1`.
    pub controller: String,
}

impl LogRow {
    /// Column `c` as a number; `controller` is text (see [`LogRow::controller`]) and gives NaN.
    pub fn get(&self, c: Column) -> f64 {
        self.numbers.get(c.index()).copied().unwrap_or(f64::NAN)
    }

    /// Three columns at once, e.g. [`Column::ETA`].
    pub fn get3(&self, cols: [Column; 3]) -> [f64; 3] {
        cols.map(|c| self.get(c))
    }

    /// The row as the writer's record; the controller column must be `NAME#EPOCH` with a
    /// valid controller name.
    pub fn to_record(&self) -> Result<TickRecord, String> {
        let label = &self.controller;
        let (name, epoch) = label
            .split_once('#')
            .ok_or_else(|| format!("controller: `{label}` is not NAME#EPOCH"))?;
        let epoch = epoch
            .parse()
            .map_err(|_| format!("controller: `{epoch}` is not an epoch"))?;
        let controller = ControllerLabel::named(name, epoch)
            .ok_or_else(|| format!("controller: `{name}` is not a controller name"))?;
        Ok(TickRecord {
            k: self.tick,
            t: self.get(Column::T),
            eta: self.get3(Column::ETA),
            nu: self.get3(Column::NU),
            eta_ref: self.get3(Column::ETA_REF),
            error: self.get3(Column::ERROR),
            tau: self.get3(Column::TAU),
            gains: Column::GAINS.map(|c| self.get(c)),
            controller,
            timing: None,
        })
    }

    /// Parses one row as the writer writes it.
    fn parse(line: &str) -> Result<LogRow, String> {
        let fields = line.split(',').count();
        if fields != Column::COUNT {
            return Err(format!("expected {} fields, got {fields}", Column::COUNT));
        }
        let mut row = LogRow {
            tick: 0,
            numbers: [0.0; Column::NUMERIC],
            controller: String::new(),
        };
        for (c, f) in Column::ALL.into_iter().zip(line.split(',')) {
            match c {
                Column::Tick => {
                    row.tick = f
                        .parse()
                        .map_err(|_| format!("tick: `{f}` is not a tick number"))?;
                    row.numbers[c.index()] = row.tick as f64;
                }
                Column::Controller => {
                    if f.split('#').next().unwrap_or("").is_empty() {
                        return Err("controller: empty".into());
                    }
                    row.controller = f.to_string();
                }
                _ => {
                    let v: f64 = f
                        .parse()
                        .map_err(|_| format!("{}: `{f}` is not a number", c.name()))?;
                    if !v.is_finite() {
                        return Err(format!("{}: `{f}` is not a finite number", c.name()));
                    }
                    row.numbers[c.index()] = v;
                }
            }
        }
        Ok(row)
    }
}

/// Why `header` is not [`LOG_HEADER`]: the first column that differs, or the count.
fn check_header(header: &str) -> Result<(), String> {
    if header == LOG_HEADER {
        return Ok(());
    }
    for (c, g) in Column::ALL.into_iter().zip(header.split(',')) {
        if c.name() != g {
            return Err(format!(
                "not a log.csv header: column {} is `{g}`, expected `{}`",
                c.index() + 1,
                c.name()
            ));
        }
    }
    let n = header.split(',').count();
    let missing = Column::ALL
        .get(n)
        .map(|c| format!(" (no `{}` column)", c.name()))
        .unwrap_or_default();
    Err(format!(
        "not a log.csv header: {n} columns, expected {}{missing}",
        Column::COUNT
    ))
}

/// The longest line of `log.csv`: a row is under 1 KiB (26 numbers of at most 24 characters,
/// a tick and a label of at most 53); a longer line is not a row, and is not held whole.
pub const MAX_LOG_LINE: usize = 4096;

/// The rows of a log, checked against the header first; stops at the first error.
#[derive(Debug)]
pub struct LogReader<R> {
    input: R,
    buf: Vec<u8>,
    /// Lines read so far, i.e. the number of the last one.
    line: u64,
    done: bool,
}

impl<R: BufRead> LogReader<R> {
    /// Reads `input`; the header is checked on the first call of `next`.
    pub fn new(input: R) -> Self {
        Self {
            input,
            buf: Vec::with_capacity(MAX_LOG_LINE + 1),
            line: 0,
            done: false,
        }
    }

    /// 1-based number of the line the last row (or error) came from.
    pub fn line(&self) -> u64 {
        self.line
    }

    fn next_line(&mut self) -> Option<Result<String, LogReadError>> {
        let l = read_line(&mut self.input, &mut self.buf, MAX_LOG_LINE, &mut self.line);
        l.map(|l| l.map(str::to_string)).transpose()
    }

    fn fail(&mut self, reason: String) -> Option<Result<LogRow, LogReadError>> {
        self.done = true;
        Some(Err(LogReadError::Line {
            line: self.line.max(1),
            reason,
        }))
    }
}

impl<R: BufRead> Iterator for LogReader<R> {
    type Item = Result<LogRow, LogReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        if self.line == 0 {
            let checked = match self.next_line() {
                None => Err("empty file: expected the log.csv header".to_string()),
                Some(Err(e)) => {
                    self.done = true;
                    return Some(Err(e));
                }
                Some(Ok(header)) => check_header(&header),
            };
            if let Err(reason) = checked {
                return self.fail(reason);
            }
        }
        let line = match self.next_line()? {
            Ok(l) => l,
            Err(e) => {
                self.done = true;
                return Some(Err(e));
            }
        };
        match LogRow::parse(&line) {
            Ok(row) => Some(Ok(row)),
            Err(reason) => self.fail(reason),
        }
    }
}

/// Whole rows (lines after the header) of a run folder's CSV file, counted without holding it.
pub fn count_rows(path: &std::path::Path) -> io::Result<u64> {
    let file = asv_files::read::open_regular(path, asv_files::read::Links::Refuse)?;
    let mut r = io::BufReader::new(file);
    let mut lines = 0u64;
    loop {
        let buf = r.fill_buf()?;
        if buf.is_empty() {
            return Ok(lines.saturating_sub(1));
        }
        lines += buf.iter().filter(|b| **b == b'\n').count() as u64;
        let n = buf.len();
        r.consume(n);
    }
}

/// Reads the rows of a log back as the writer's records (the controller column must name a
/// built-in kind), exactly, one at a time.
pub fn read_rows(input: impl BufRead) -> impl Iterator<Item = Result<TickRecord, LogReadError>> {
    let mut rows = LogReader::new(input);
    std::iter::from_fn(move || {
        let row = rows.next()?;
        let line = rows.line();
        Some(row.and_then(|r| {
            r.to_record()
                .map_err(|reason| LogReadError::Line { line, reason })
        }))
    })
}
