//! `log.csv` as the tests read it: through the log's own reader (which refuses a wrong
//! header, a short row or a non-finite number, naming line and column), with columns also by
//! header name for the tests' convenience.

use std::path::Path;

use asv_run_folder::record::{Column, LogReader, LogRow};

/// A parsed `log.csv`: the header line as written and each row.
pub struct Log {
    pub header: String,
    pub rows: Vec<Row>,
}

/// One row of `log.csv`: the reader's row (`tick`, `controller`, `get(Column)`), plus
/// columns by header name.
pub struct Row(pub LogRow);

impl std::ops::Deref for Row {
    type Target = LogRow;

    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl Row {
    /// Float column `name` (`t` … `kd_psi`), resolved through the log's column enum.
    pub fn get(&self, name: &str) -> f64 {
        let c = Column::from_name(name).unwrap_or_else(|| panic!("no column {name}"));
        assert!(
            !matches!(c, Column::Tick | Column::Controller),
            "{name} is not a float column"
        );
        self.0.get(c)
    }

    /// Three columns as an array.
    pub fn get3(&self, names: [&str; 3]) -> [f64; 3] {
        names.map(|n| self.get(n))
    }
}

/// Reads and parses a log file; panics naming the file, line and column of any fault.
pub fn read_log(path: &Path) -> Log {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = text.lines().next().expect("log has a header").to_string();
    let rows = LogReader::new(text.as_bytes())
        .map(|r| Row(r.unwrap_or_else(|e| panic!("{}: {e}", path.display()))))
        .collect();
    Log { header, rows }
}

/// Reads `timing.csv` through its own reader; panics naming the file and line of any fault.
pub fn read_timing(path: &Path) -> Vec<asv_run_folder::record::TickTiming> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    asv_run_folder::record::TimingReader::new(text.as_bytes())
        .map(|r| r.unwrap_or_else(|e| panic!("{}: {e}", path.display())))
        .collect()
}
