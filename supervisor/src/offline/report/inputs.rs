//! Reading run folders: `log.csv` through the log's own reader, `metrics.json` and
//! `timing.json` with the types that write them.

use std::collections::HashSet;
use std::io;
use std::path::{Path, PathBuf};

use plotters::style::RGBColor;
use serde::de::DeserializeOwned;

use super::draw::{Mark, LIMIT, PALETTE};
use super::files::{line_error, open_optional, open_run_file};
use super::ticks::{read_ticks, TickSeries};
use super::ReportError;
use crate::metrics;
use crate::output::TIMING_CSV;
use asv_node::scenario::Scenario;
use asv_run_folder::metrics_json::Metrics;
use asv_run_folder::record::{Column, LogReader};
use asv_run_folder::run_json::{RunInfo, MAX_RUN_JSON_BYTES, RUN_JSON, SCENARIO_COPY};
use asv_run_folder::timing_json::Timing;

/// One run folder, read.
#[derive(Debug, Clone)]
pub(super) struct Run {
    /// Legend label, unique among the runs of a report.
    pub label: String,
    pub scenario: String,
    /// The numeric columns of `log.csv`, column-major, by [`Column::index`].
    cols: Vec<Vec<f64>>,
    pub timing: Option<Timing>,
    /// `timing.csv`, as the timing figure draws it (absent from older runs' folders).
    pub ticks: Option<TickSeries>,
    pub color: RGBColor,
    /// Where another controller instance took over: the time plots mark them.
    pub events: Vec<Event>,
    /// `controller.tau_max` of the folder's `scenario.toml`, if it has one (N, N, N·m).
    pub tau_max: Option<[f64; 3]>,
    /// RMSE of x, y, ψ and of the planar position, from `metrics.json`.
    pub rmse: Option<[f64; 4]>,
}

/// A change of controller instance during a run.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Event {
    /// `t` of its first tick, s.
    pub t: f64,
    /// Its first tick.
    pub tick: u64,
    /// The new instance, e.g. `fuzzy-pid#2`.
    pub controller: String,
    /// A restart after a failure (else a swap).
    pub restart: bool,
}

impl Run {
    /// Column `c` over the run (empty for `controller`, which is not a number).
    pub fn col(&self, c: Column) -> &[f64] {
        self.cols.get(c.index()).map_or(&[], |v| v)
    }

    pub fn t_end(&self) -> f64 {
        self.col(Column::T).last().copied().unwrap_or(0.0)
    }

    /// The log's tick period, s (0 for a log of one row).
    pub fn dt(&self) -> f64 {
        let t = self.col(Column::T);
        if t.len() > 1 {
            t[1] - t[0]
        } else {
            0.0
        }
    }

    pub fn same_reference(&self, other: &Run) -> bool {
        Column::ETA_REF
            .into_iter()
            .all(|c| self.col(c) == other.col(c))
    }
}

/// The swaps and restarts of every run, as markers: a restart in the limit colour, a swap in
/// its run's colour, each named by the instance that took over: every time panel draws
/// these, so that a figure's swaps are where the others' are.
pub(super) fn marks<'a>(runs: impl IntoIterator<Item = &'a Run>) -> Vec<Mark> {
    runs.into_iter()
        .flat_map(|r| {
            r.events.iter().map(|e| Mark {
                x: e.t,
                color: if e.restart { LIMIT } else { r.color },
                label: match e.restart {
                    true => format!("restart → {}", e.controller),
                    false => format!("→ {}", e.controller),
                },
            })
        })
        .filter(|m| m.x.is_finite())
        .collect()
}

/// Reads one run folder.
pub(super) fn read_run(dir: &Path) -> Result<Run, ReportError> {
    let partial = dir.join("log.csv.partial");
    if !dir.join("log.csv").exists() && partial.is_file() {
        return Err(ReportError::Partial {
            dir: dir.to_path_buf(),
            ticks: count_rows(&partial)?,
        });
    }
    let (cols, controllers) = read_log(&dir.join("log.csv"))?;
    let metrics = read_optional_json::<Metrics>(&dir.join("metrics.json"))?;
    let events = read_events(dir, &cols, &controllers)?;
    let tau_max = read_tau_max(dir)?;
    let rmse = metrics
        .as_ref()
        .map(|m| [m.x.rmse, m.y.rmse, m.psi.rmse, m.position.rmse]);
    let timing = read_optional_json::<Timing>(&dir.join("timing.json"))?;
    let rows = cols[Column::Tick.index()].len() as u64;
    let ticks = read_ticks(&dir.join(TIMING_CSV), rows)?;
    if ticks.is_none() && timing.is_some() {
        tracing::warn!(
            "{}: no {TIMING_CSV} (a run written before per-tick timing was recorded): no timing figure for it",
            dir.display()
        );
    }
    let dir_name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| dir.display().to_string());
    let (scenario, controller, complete) = match metrics {
        Some(m) => (m.scenario, m.controller, m.complete),
        None => (
            dir_name,
            metrics::timeline_label(controllers.iter().map(|(t, c)| (*t, c.as_str()))),
            true,
        ),
    };
    let partial = match complete {
        true => String::new(),
        false => format!(" (partial: {} ticks)", cols[Column::Tick.index()].len()),
    };
    Ok(Run {
        label: format!("{controller} / {scenario}{partial}"),
        scenario,
        cols,
        timing,
        ticks,
        color: PALETTE[0],
        events,
        tau_max,
        rmse,
    })
}

/// The controller changes of a run: from `run.json`'s timeline when the folder has one
/// (which tells restarts from swaps), else from the log's `controller` column (a new epoch
/// of the same law counts as a restart).
fn read_events(dir: &Path, cols: &[Vec<f64>], log: &Timeline) -> Result<Vec<Event>, ReportError> {
    let ticks = &cols[Column::Tick.index()];
    let times = &cols[Column::T.index()];
    let t_of = |tick: u64| {
        let i = ticks.partition_point(|k| *k < tick as f64);
        times.get(i).copied().unwrap_or(f64::NAN)
    };
    if dir.join(RUN_JSON).exists() {
        let info = RunInfo::read(dir).map_err(|reason| ReportError::Json {
            path: dir.join(RUN_JSON),
            reason,
        })?;
        return Ok(info
            .controller_timeline
            .iter()
            .skip(1)
            .map(|e| Event {
                t: t_of(e.first_tick),
                tick: e.first_tick,
                controller: e.controller.clone(),
                restart: e.cause == "restart",
            })
            .collect());
    }
    let name = |label: &str| label.split('#').next().unwrap_or_default().to_string();
    Ok(log
        .windows(2)
        .map(|w| Event {
            t: t_of(w[1].0),
            tick: w[1].0,
            controller: w[1].1.clone(),
            restart: name(&w[0].1) == name(&w[1].1),
        })
        .collect())
}

/// `controller.tau_max` of `DIR/scenario.toml`, when the folder kept its scenario.
fn read_tau_max(dir: &Path) -> Result<Option<[f64; 3]>, ReportError> {
    let path = dir.join(SCENARIO_COPY);
    if !path.exists() {
        return Ok(None);
    }
    let s = Scenario::load(&path).map_err(|e| ReportError::Json {
        path: path.clone(),
        reason: format!("{}: {}", e.key, e.reason),
    })?;
    Ok(Some(s.controller.pid.tau_max))
}

/// Makes labels unique (appending the folder name, then a number) and assigns colours.
pub(super) fn label_runs(runs: &mut [Run], dirs: &[PathBuf]) {
    let count = |runs: &[Run], l: &str| runs.iter().filter(|r| r.label == l).count();
    let clashing: Vec<bool> = runs.iter().map(|r| count(runs, &r.label) > 1).collect();
    for (i, run) in runs.iter_mut().enumerate() {
        if clashing[i] {
            run.label = format!("{} ({})", run.label, dirs[i].display());
        }
    }
    let mut seen = HashSet::new();
    for (i, run) in runs.iter_mut().enumerate() {
        if !seen.insert(run.label.clone()) {
            run.label = format!("{} #{}", run.label, i + 1);
        }
        run.color = PALETTE[i % PALETTE.len()];
    }
}

/// Reads `path` (at most [`MAX_RUN_JSON_BYTES`]) as `T`, or `None` when it does not exist.
pub(super) fn read_optional_json<T: DeserializeOwned>(
    path: &Path,
) -> Result<Option<T>, ReportError> {
    let Some(file) = open_optional(path)? else {
        return Ok(None);
    };
    let text = asv_files::read::read_bounded(file, MAX_RUN_JSON_BYTES).map_err(|source| {
        ReportError::Read {
            path: path.to_path_buf(),
            source,
        }
    })?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| ReportError::Json {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })
}

/// Whole rows (lines after the header) of a log, counted without holding it.
fn count_rows(path: &Path) -> Result<u64, ReportError> {
    asv_run_folder::record::count_rows(path).map_err(|source| ReportError::Read {
        path: path.to_path_buf(),
        source,
    })
}

/// Each controller instance of a log (`pid#1`) with its first tick.
type Timeline = Vec<(u64, String)>;

/// Reads `log.csv`: its numeric columns (column-major) and the controller timeline, each
/// instance (`pid#1`) with its first tick.
fn read_log(path: &Path) -> Result<(Vec<Vec<f64>>, Timeline), ReportError> {
    let file = open_run_file(path).map_err(|source| ReportError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let numeric = &Column::ALL[..Column::NUMERIC];
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); numeric.len()];
    let mut timeline = Timeline::new();
    for row in LogReader::new(io::BufReader::with_capacity(1 << 16, file)) {
        let row = row.map_err(|e| line_error(path, e))?;
        for (col, c) in cols.iter_mut().zip(numeric) {
            col.push(row.get(*c));
        }
        if timeline.last().map(|(_, l)| l.as_str()) != Some(row.controller.as_str()) {
            timeline.push((row.tick, row.controller));
        }
    }
    if timeline.is_empty() {
        return Err(ReportError::Log {
            path: path.to_path_buf(),
            line: 2,
            reason: "no rows after the header".into(),
        });
    }
    Ok((cols, timeline))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::offline::report::tests::{stats, timing};
    use asv_run_folder::json::write as write_json;
    use asv_run_folder::timing_json::Mode;
    use std::fs;

    #[test]
    fn timing_json_reads_back_as_written() {
        let tmp = tempfile::tempdir().expect("temp dir");
        let path = tmp.path().join("timing.json");
        for mode in [Mode::Realtime, Mode::Lockstep] {
            let t = Timing {
                mode,
                rt_priority: None,
                ..timing(stats(3.5), stats(11.0))
            };
            write_json(&path, &t).expect("writing timing.json");
            let text = fs::read_to_string(&path).expect("timing.json");
            assert!(text.contains(&format!("\"mode\": \"{mode}\"")), "{text}");
            let back: Timing = read_optional_json(&path)
                .expect("our own timing.json reads")
                .expect("it exists");
            assert_eq!(back, t);
            assert_eq!(
                serde_json::to_string_pretty(&back).expect("again") + "\n",
                text
            );
        }
    }

    #[test]
    fn an_unknown_mode_is_refused_naming_the_file() {
        let tmp = tempfile::tempdir().expect("temp dir");
        let path = tmp.path().join("timing.json");
        let text = serde_json::to_string(&timing(stats(1.0), stats(2.0)))
            .expect("serialising")
            .replace("\"realtime\"", "\"sometimes\"");
        fs::write(&path, text).expect("writing");
        let e = read_optional_json::<Timing>(&path).expect_err("not a mode");
        let msg = e.to_string();
        assert!(matches!(e, ReportError::Json { .. }), "{e:?}");
        assert!(
            msg.starts_with(&format!("{}: unknown variant `sometimes`", path.display())),
            "{msg}"
        );
    }
}
