//! Helpers shared by the integration tests: paths, running `asv`, reading `log.csv`.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("supervisor/ sits in the repository root")
        .to_path_buf()
}

/// A file of the repository.
pub fn repo_file(rel: &str) -> PathBuf {
    repo().join(rel)
}

/// Runs the `asv` binary with `args` from the repository root.
pub fn asv(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_asv"))
        .args(args)
        .current_dir(repo())
        .env_remove("RUST_LOG")
        .output()
        .expect("the asv binary starts")
}

/// A parsed `log.csv`: the header and each row's fields, floats parsed back exactly.
pub struct Log {
    pub header: String,
    pub rows: Vec<Row>,
}

/// One row of `log.csv`.
pub struct Row {
    pub tick: u64,
    pub values: Vec<f64>,
    pub controller: String,
}

impl Row {
    /// Column `name` (by the SPEC's header order) as f64.
    pub fn get(&self, name: &str) -> f64 {
        let idx = asv::record::LOG_HEADER
            .split(',')
            .position(|c| c == name)
            .unwrap_or_else(|| panic!("no column {name}"));
        assert!((1..26).contains(&idx), "{name} is not a float column");
        self.values[idx - 1]
    }

    /// Three columns as an array.
    pub fn get3(&self, names: [&str; 3]) -> [f64; 3] {
        names.map(|n| self.get(n))
    }
}

/// Reads and parses a log file.
pub fn read_log(path: &Path) -> Log {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines.next().expect("log has a header").to_string();
    let rows = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 27, "row has 27 fields: {l}");
            Row {
                tick: f[0].parse().expect("integer tick"),
                values: f[1..26]
                    .iter()
                    .map(|v| v.parse().expect("float field"))
                    .collect(),
                controller: f[26].to_string(),
            }
        })
        .collect();
    Log { header, rows }
}
