//! `asv export`: a finished run folder in another format — today `run.mcap`, from `log.csv`
//! and (for `asv run` folders) `timing.csv`, through the same writer as `asv run --mcap`, so
//! that the two give the same bytes.

use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::Path;

use crate::output::BadInput;
use asv_files::read::{open_regular, Links};
use asv_files::{create_partial, WriteError};
use asv_run_folder::record::mcap_log::{McapError, McapLog, McapOptions};
use asv_run_folder::record::{read_rows, TimingReader, LOG_HEADER};
use asv_run_folder::run_json::{RunInfo, Stamp, RUN_JSON};

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// A file of the folder is missing or not what a run writes (exit 2).
    #[error(transparent)]
    Bad(#[from] BadInput),
    /// The output could not be written (exit 1).
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// Writes `out_dir/name` (atomically, 0600) as the MCAP of the run in `dir`; returns the rows
/// exported.
pub fn export_mcap(dir: &Path, out_dir: &Path, name: &str) -> Result<u64, ExportError> {
    let bad = |path: &Path, e: &dyn std::fmt::Display| BadInput(format!("{}: {e}", path.display()));
    let options = mcap_options(dir)?;
    let timing_path = dir.join(crate::output::TIMING_CSV);
    let mut timing = match open_regular(&timing_path, Links::Refuse) {
        Ok(f) => Some(TimingReader::new(BufReader::with_capacity(1 << 16, f))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => return Err(bad(&timing_path, &e).into()),
    };
    let (partial, file) = create_partial(out_dir, name)?;
    let result = write_rows(dir, &options, file, timing.as_mut(), &partial);
    match result {
        Ok((rows, out)) => {
            crate::output::finish_mcap_as(out_dir, name, out)?;
            Ok(rows)
        }
        Err(e) => {
            // Nothing half-written stays behind.
            let _ = std::fs::remove_file(&partial);
            Err(e)
        }
    }
}

type Timing = TimingReader<BufReader<File>>;

/// What the live run gave `run.mcap`, read back from the folder: tick 0's UTC from
/// `run.json` and the reference path and row count from a first pass over `log.csv`.
fn mcap_options(dir: &Path) -> Result<McapOptions, BadInput> {
    let log_path = dir.join("log.csv");
    let bad = |e: &dyn std::fmt::Display| BadInput(format!("{}: {e}", log_path.display()));
    let log = open_regular(&log_path, Links::Refuse).map_err(|e| bad(&e))?;
    let mut path = McapOptions::reference_points();
    let mut planned = 0;
    for row in read_rows(BufReader::with_capacity(1 << 16, log)) {
        let r = row.map_err(|e| bad(&e))?;
        path.push(r.k, [r.eta_ref[0], r.eta_ref[1]]);
        planned += 1;
    }
    Ok(McapOptions {
        start_utc_ns: start_utc_ns(dir)?,
        planned,
        reference_path: path,
    })
}

/// Tick 0's UTC, in ns: `run.json`'s `started_utc` (to the second, as the live run dated its
/// own `run.mcap`). A folder without `run.json` (a `log.csv` alone, from another tool) says
/// nothing of when it ran: its file starts at 0, 1970.
fn start_utc_ns(dir: &Path) -> Result<u64, BadInput> {
    let path = dir.join(RUN_JSON);
    if fs_missing(&path) {
        return Ok(0);
    }
    let info = RunInfo::read(dir).map_err(BadInput)?;
    Stamp::parse_rfc3339(&info.started_utc)
        .map(Stamp::unix_ns)
        .ok_or_else(|| {
            BadInput(format!(
                "{}: started_utc `{}` is not YYYY-MM-DDTHH:MM:SSZ",
                path.display(),
                info.started_utc
            ))
        })
}

/// Whether nothing at all (not even a dangling link) is at `path`.
fn fs_missing(path: &Path) -> bool {
    matches!(std::fs::symlink_metadata(path), Err(e) if e.kind() == std::io::ErrorKind::NotFound)
}

fn write_rows(
    dir: &Path,
    options: &McapOptions,
    file: File,
    mut timing: Option<&mut Timing>,
    partial: &Path,
) -> Result<(u64, McapLog<BufWriter<File>>), ExportError> {
    let log_path = dir.join("log.csv");
    let timing_path = dir.join(crate::output::TIMING_CSV);
    let bad = |path: &Path, e: &dyn std::fmt::Display| BadInput(format!("{}: {e}", path.display()));
    let log = open_regular(&log_path, Links::Refuse).map_err(|e| bad(&log_path, &e))?;
    // The writer's I/O error itself (a full disk says so), naming the file being written.
    let write = |e: McapError| WriteError {
        path: partial.to_path_buf(),
        what: "writing",
        cause: e.into_io(),
    };
    let mut out = McapLog::new(BufWriter::with_capacity(1 << 16, file), options).map_err(write)?;
    let mut rows = 0;
    for row in read_rows(BufReader::with_capacity(1 << 16, log)) {
        let mut r = row.map_err(|e| bad(&log_path, &e))?;
        if let Some(t) = timing.as_mut() {
            let tick = match t.next() {
                Some(Ok(tick)) if tick.tick == r.k => tick,
                Some(Ok(tick)) => {
                    return Err(bad(
                        &timing_path,
                        &format!("tick {} where log.csv has tick {}", tick.tick, r.k),
                    )
                    .into())
                }
                Some(Err(e)) => return Err(bad(&timing_path, &e).into()),
                None => return Err(bad(&timing_path, &format!("ends before tick {}", r.k)).into()),
            };
            r = r.with_timing(tick);
        }
        out.push(&r).map_err(write)?;
        rows += 1;
    }
    if rows == 0 {
        return Err(bad(
            &log_path,
            &format!("no rows after the header `{LOG_HEADER}`"),
        )
        .into());
    }
    Ok((rows, out))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{simulate, SimOptions};
    use asv_controller::ControllerKind;

    /// A run folder of `seconds` of the shipped circle, in `dir`.
    fn run_folder(dir: &Path, seconds: f64) {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/circular.toml");
        let s = asv_node::scenario::Scenario::load(&path)
            .expect("the shipped scenario")
            .with_duration(seconds)
            .expect("a shorter run");
        let records = simulate(&s, &SimOptions::single(ControllerKind::Pid));
        crate::output::write_log_file(dir, &records).expect("log.csv");
    }

    /// `/dev/full` fails every write with ENOSPC: the error names the file and says so,
    /// whether it comes while rows stream (a long run) or when the file is finished.
    #[test]
    fn a_full_disk_says_no_space_left_naming_the_file() {
        let tmp = tempfile::tempdir().expect("temp dir");
        for (name, seconds) in [("long", 30.0), ("short", 0.05)] {
            let dir = tmp.path().join(name);
            std::fs::create_dir(&dir).expect("mkdir");
            run_folder(&dir, seconds);
            let full = std::fs::OpenOptions::new()
                .write(true)
                .open("/dev/full")
                .expect("/dev/full");
            let partial = dir.join("run.mcap.partial");
            let options = mcap_options(&dir).expect("the folder reads");
            let e = match write_rows(&dir, &options, full, None, &partial) {
                Ok((_, out)) => crate::output::finish_mcap_as(&dir, "run.mcap", out)
                    .map(|()| panic!("{name}: nothing can be written to /dev/full"))
                    .unwrap_err()
                    .to_string(),
                Err(e) => e.to_string(),
            };
            assert!(
                e.starts_with(&format!("{}: writing: ", partial.display()))
                    && e.contains("No space left on device"),
                "{name}: {e}"
            );
        }
    }
}
