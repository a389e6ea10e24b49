//! Writing our CSV files: a format ([`RowFormat`]) streamed row by row ([`RowWriter`]), so a
//! run of any length holds no rows in memory.

use std::io::{self, Write};

/// A CSV format of ours: its header and how one row is written.
pub trait RowFormat {
    /// What one row holds.
    type Row;
    /// The header line, without its newline.
    const HEADER: &'static str;
    /// Writes one row with its newline.
    fn write(out: &mut impl Write, row: &Self::Row) -> io::Result<()>;
}

/// A file of format `F` written row by row as ticks complete, so a run of any length holds
/// no rows in memory: the header on creation, then one row per tick.
#[derive(Debug)]
pub struct RowWriter<W: Write, F> {
    out: W,
    rows: u64,
    format: std::marker::PhantomData<F>,
}

impl<W: Write, F: RowFormat> RowWriter<W, F> {
    /// Starts the file on `out` with its header.
    pub fn new(mut out: W) -> io::Result<Self> {
        writeln!(out, "{}", F::HEADER)?;
        Ok(Self {
            out,
            rows: 0,
            format: std::marker::PhantomData,
        })
    }

    /// Appends row `r`.
    pub fn row(&mut self, r: &F::Row) -> io::Result<()> {
        F::write(&mut self.out, r)?;
        self.rows += 1;
        Ok(())
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Flushes and hands back the writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}
