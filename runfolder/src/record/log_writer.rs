//! Writing `log.csv`: one [`TickRecord`] a row, floats in the shortest form that round-trips,
//! so every mode gives the same bytes.

use std::io::{self, Write};

use super::column::{Column, LOG_HEADER};
use super::number;
use super::rows::{RowFormat, RowWriter};
use super::tick::TickRecord;

/// Writes one row; floats in the shortest form that round-trips, as Rust's `{:?}` writes them
/// (SPEC §7), so equal values give equal bytes.
pub fn write_row(out: &mut impl Write, r: &TickRecord) -> io::Result<()> {
    number::write_u64(out, r.k)?;
    for c in &Column::ALL[Column::T.index()..Column::NUMERIC] {
        out.write_all(b",")?;
        number::write_f64(out, r.get(*c))?;
    }
    out.write_all(b",")?;
    out.write_all(r.controller.name().as_bytes())?;
    out.write_all(b"#")?;
    number::write_u64(out, r.controller.epoch.into())?;
    out.write_all(b"\n")
}

/// Writes a whole log.
pub fn write_log(out: &mut impl Write, records: &[TickRecord]) -> io::Result<()> {
    let mut w = LogWriter::new(out)?;
    for r in records {
        w.row(r)?;
    }
    w.finish().map(|_| ())
}

/// `log.csv`'s format.
#[derive(Debug)]
pub struct LogFormat;

impl RowFormat for LogFormat {
    type Row = TickRecord;
    const HEADER: &'static str = LOG_HEADER;
    fn write(out: &mut impl Write, row: &TickRecord) -> io::Result<()> {
        write_row(out, row)
    }
}

/// `log.csv` as it streams.
pub type LogWriter<W> = RowWriter<W, LogFormat>;
