//! `asv study`: a matrix of paths × controllers × disturbance cases × seeds, simulated in
//! process in parallel (rayon), and its statistics — the mean of each metric with a 95 %
//! confidence interval, and the paired difference Fuzzy-PID − PID with its interval. Pure:
//! the spec's text and the scenarios' texts in, rows and summaries out.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use asv_controller::ControllerKind;

use crate::sim::simulate_metrics;
use asv_node::scenario::Scenario;
pub use asv_run_folder::summary_json::{Estimate, Group, Summary};

/// The most runs a study may have.
pub const MAX_RUNS: usize = 100_000;
/// The most seeds per random case.
pub const MAX_SEEDS: u64 = 1000;
/// Disturbance kinds drawn from a seed: their cases run once per seed; the others once.
const RANDOM_KINDS: [&str; 2] = ["gauss-markov", "waves"];

/// A spec or a scenario it names that cannot be used: `file: key: reason` (exit 2).
#[derive(Debug, thiserror::Error)]
#[error("{}: {key}: {reason}", file.display())]
pub struct StudyError {
    /// The file at fault.
    pub file: PathBuf,
    /// The key.
    pub key: String,
    /// Why.
    pub reason: String,
}

/// One entry of `scenarios`: a file for every controller, or for one.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum Entry {
    File(String),
    Bound {
        file: String,
        #[serde(default)]
        controller: Option<String>,
        #[serde(default)]
        label: Option<String>,
    },
}

impl Entry {
    /// The scenario file it names, as written (relative to the spec's folder).
    fn file(&self) -> &str {
        match self {
            Entry::File(file) | Entry::Bound { file, .. } => file,
        }
    }
}

/// One disturbance case.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct CaseFile {
    name: String,
    disturbance: toml::Table,
}

impl CaseFile {
    /// Whether its disturbance is drawn from a seed (it runs once per seed).
    fn is_random(&self) -> bool {
        let kind = self.disturbance.get("kind").and_then(toml::Value::as_str);
        RANDOM_KINDS.contains(&kind.unwrap_or("none"))
    }
}

/// The spec file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecFile {
    name: String,
    #[serde(default)]
    description: String,
    scenarios: Vec<Entry>,
    #[serde(default = "both")]
    controllers: Vec<String>,
    #[serde(default = "ten")]
    seeds: u64,
    #[serde(default = "one")]
    seed: u64,
    #[serde(default)]
    duration: Option<f64>,
    case: Vec<CaseFile>,
}

fn both() -> Vec<String> {
    vec!["pid".into(), "fuzzy-pid".into()]
}
fn ten() -> u64 {
    10
}
fn one() -> u64 {
    1
}

/// One simulation of the matrix.
#[derive(Debug, Clone)]
pub struct Job {
    /// The path's label (pairs runs of different controllers).
    pub label: String,
    /// The scenario's name.
    pub scenario: String,
    /// The law.
    pub controller: ControllerKind,
    /// The case's name.
    pub case: String,
    /// The disturbance's seed, for a random case.
    pub seed: Option<u64>,
    run: Scenario,
}

/// A parsed, checked study.
#[derive(Debug, Clone)]
pub struct Study {
    /// Its name (names the output folder).
    pub name: String,
    /// Free text.
    pub description: String,
    /// Every run, in the order of `study.csv`.
    pub jobs: Vec<Job>,
}

/// One row of `study.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyRow {
    /// The path's label.
    pub label: String,
    /// The scenario's name.
    pub scenario: String,
    /// The law.
    pub controller: String,
    /// The case.
    pub case: String,
    /// The disturbance's seed (empty for a deterministic case).
    pub seed: Option<u64>,
    /// RMSE per axis `[x, y, ψ]`.
    pub rmse: [f64; 3],
    /// IAE per axis.
    pub iae: [f64; 3],
    /// RMSE of the planar position.
    pub position_rmse: f64,
}

/// `study.csv`'s header.
pub const STUDY_HEADER: &str =
    "label,scenario,controller,case,seed,x_rmse,x_iae,y_rmse,y_iae,psi_rmse,psi_iae,position_rmse";

/// The metrics a summary has, in `study.csv`'s order.
pub const METRICS: [&str; 7] = [
    "x_rmse",
    "x_iae",
    "y_rmse",
    "y_iae",
    "psi_rmse",
    "psi_iae",
    "position_rmse",
];

impl StudyRow {
    /// The metrics in [`METRICS`]' order.
    pub fn metrics(&self) -> [f64; 7] {
        [
            self.rmse[0],
            self.iae[0],
            self.rmse[1],
            self.iae[1],
            self.rmse[2],
            self.iae[2],
            self.position_rmse,
        ]
    }

    /// The row as `study.csv` writes it (floats in shortest round-trip form).
    pub fn csv_line(&self) -> String {
        let mut out = format!(
            "{},{},{},{},{}",
            self.label,
            self.scenario,
            self.controller,
            self.case,
            self.seed.map(|s| s.to_string()).unwrap_or_default()
        );
        for v in self.metrics() {
            out.push(',');
            out.push_str(&format!("{v:?}"));
        }
        out
    }
}

/// Parses and checks the spec at `path` (its text `text`): every scenario it names is loaded
/// (relative to the spec's folder) and every case applied to it and validated as a scenario
/// file would be.
pub fn parse(path: &Path, text: &str) -> Result<Study, StudyError> {
    let at = At(path);
    let f = read_spec(at, text)?;
    let kinds = check_spec(at, &f)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let matrix = Matrix {
        at,
        f: &f,
        kinds: &kinds,
    };
    let mut jobs = Vec::new();
    for (i, e) in f.scenarios.iter().enumerate() {
        matrix.entry_jobs(i, e, &base.join(e.file()), &mut jobs)?;
    }
    debug_assert_eq!(
        count_runs(&f, kinds.len()),
        Some(jobs.len() as u64),
        "the count is the matrix's"
    );
    Ok(Study {
        name: f.name,
        description: f.description,
        jobs,
    })
}

/// Errors of the spec file at this path.
#[derive(Clone, Copy)]
struct At<'a>(&'a Path);

impl At<'_> {
    fn err(self, key: &str, reason: String) -> StudyError {
        StudyError {
            file: self.0.to_path_buf(),
            key: key.to_string(),
            reason,
        }
    }
}

/// The spec's TOML into its tables, the key of any mistake named.
fn read_spec(at: At<'_>, text: &str) -> Result<SpecFile, StudyError> {
    let table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| at.err("(syntax)", e.message().replace('\n', "; ")))?;
    serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
        let key = e.path().to_string();
        at.err(
            if key.is_empty() || key == "." {
                "(top level)"
            } else {
                &key
            },
            e.inner().to_string(),
        )
    })
}

/// The spec's own limits (name, seeds, controllers, scenarios, cases, the size of the
/// matrix), before any scenario is loaded; its controllers, each once, in order.
fn check_spec(at: At<'_>, f: &SpecFile) -> Result<Vec<ControllerKind>, StudyError> {
    let name_ok = |n: &str| {
        !n.is_empty()
            && n.len() <= 64
            && n.chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    };
    if !name_ok(&f.name) {
        return Err(at.err(
            "name",
            "must be 1 to 64 ASCII letters, digits, '-' or '_' (it names the output folder)".into(),
        ));
    }
    if !(1..=MAX_SEEDS).contains(&f.seeds) {
        return Err(at.err(
            "seeds",
            format!("must be 1 to {MAX_SEEDS}, got {}", f.seeds),
        ));
    }
    let mut kinds = Vec::new();
    for (i, c) in f.controllers.iter().enumerate() {
        let kind: ControllerKind = c.parse().map_err(|e: asv_controller::UnknownController| {
            at.err(&format!("controllers[{i}]"), e.to_string())
        })?;
        if !kinds.contains(&kind) {
            kinds.push(kind);
        }
    }
    let empty = [
        (
            kinds.is_empty(),
            "controllers",
            "must name at least one controller",
        ),
        (
            f.scenarios.is_empty(),
            "scenarios",
            "must name at least one scenario file",
        ),
        (f.case.is_empty(), "case", "must have at least one [[case]]"),
    ];
    if let Some((_, key, why)) = empty.iter().find(|(is, _, _)| *is) {
        return Err(at.err(key, (*why).into()));
    }
    for (i, c) in f.case.iter().enumerate() {
        if f.case[..i].iter().any(|o| o.name == c.name) {
            return Err(at.err(
                &format!("case[{i}].name"),
                format!("`{}` is used twice", c.name),
            ));
        }
    }
    match count_runs(f, kinds.len()) {
        Some(n) if n <= MAX_RUNS as u64 => Ok(kinds),
        runs => {
            let n = runs.map_or("more than 2^64".into(), |n| n.to_string());
            Err(at.err("runs", format!("{n} runs exceed the limit of {MAX_RUNS}")))
        }
    }
}

/// The checked spec and its controllers, which every scenario entry is multiplied by.
struct Matrix<'a> {
    at: At<'a>,
    f: &'a SpecFile,
    kinds: &'a [ControllerKind],
}

impl Matrix<'_> {
    /// The jobs of scenario entry `i` (its file at `scenario_path`): its laws × every case × its
    /// seeds, each disturbance applied and validated.
    fn entry_jobs(
        &self,
        i: usize,
        entry: &Entry,
        scenario_path: &Path,
        jobs: &mut Vec<Job>,
    ) -> Result<(), StudyError> {
        let (at, f, kinds) = (self.at, self.f, self.kinds);
        let (controller, label) = match entry {
            Entry::File(_) => (None, None),
            Entry::Bound {
                controller, label, ..
            } => (controller.as_ref(), label.as_ref()),
        };
        let key = format!("scenarios[{i}]");
        let s = Scenario::load(scenario_path).map_err(|e| {
            at.err(
                &key,
                format!("{}: {}: {}", e.file.display(), e.key, e.reason),
            )
        })?;
        let s = match f.duration {
            Some(d) => s
                .with_duration(d)
                .map_err(|e| at.err("duration", e.reason.clone()))?,
            None => s,
        };
        let s = s.without_swaps();
        let laws: Vec<ControllerKind> = match controller {
            Some(c) => vec![c.parse().map_err(|e: asv_controller::UnknownController| {
                at.err(&format!("{key}.controller"), e.to_string())
            })?],
            None => kinds.to_vec(),
        };
        let label = label.cloned().unwrap_or_else(|| s.name.clone());
        for (ci, case) in f.case.iter().enumerate() {
            let seeds: Vec<Option<u64>> = match case.is_random() {
                true => (0..f.seeds).map(|k| Some(f.seed.wrapping_add(k))).collect(),
                false => vec![None],
            };
            for seed in seeds {
                let run = with_disturbance(&s, &case.disturbance, seed)
                    .map_err(|(k, reason)| at.err(&format!("case[{ci}].{k}"), reason))?;
                for law in &laws {
                    jobs.push(Job {
                        label: label.clone(),
                        scenario: s.name.clone(),
                        controller: *law,
                        case: case.name.clone(),
                        seed,
                        run: run.clone(),
                    });
                }
            }
        }
        Ok(())
    }
}

/// The runs of the matrix, from the spec's sizes alone (before any scenario is loaded or any
/// job built, so that a huge spec is refused at once): per scenario entry its laws × per case
/// its seeds. `None` if the count overflows.
fn count_runs(f: &SpecFile, kinds: usize) -> Option<u64> {
    let per_law = f.case.iter().try_fold(0u64, |sum, c| {
        sum.checked_add(if c.is_random() { f.seeds } else { 1 })
    })?;
    f.scenarios.iter().try_fold(0u64, |sum, e| {
        let laws = match e {
            Entry::Bound {
                controller: Some(_),
                ..
            } => 1,
            _ => kinds as u64,
        };
        sum.checked_add(laws.checked_mul(per_law)?)
    })
}

/// `s` with its `[disturbance]` replaced by `table` (its `seed` set to `seed`, if given),
/// validated as a scenario file; an error names the key inside the disturbance.
fn with_disturbance(
    s: &Scenario,
    table: &toml::Table,
    seed: Option<u64>,
) -> Result<Scenario, (String, String)> {
    let mut doc: toml_edit::DocumentMut = s
        .text()
        .parse()
        .map_err(|e: toml_edit::TomlError| ("disturbance".to_string(), e.to_string()))?;
    let mut t = table.clone();
    if let Some(seed) = seed {
        let v = i64::try_from(seed).map_err(|_| ("seed".to_string(), "too large".to_string()))?;
        t.insert("seed".into(), toml::Value::Integer(v));
    }
    let text = toml::to_string(&t).map_err(|e| ("disturbance".to_string(), e.to_string()))?;
    let fresh: toml_edit::DocumentMut = text
        .parse()
        .map_err(|e: toml_edit::TomlError| ("disturbance".to_string(), e.to_string()))?;
    doc["disturbance"] = toml_edit::Item::Table(fresh.as_table().clone());
    let duration = s.duration;
    let parsed = Scenario::parse(&s.source, &doc.to_string()).map_err(|e| {
        let key = e
            .key
            .strip_prefix("disturbance.")
            .unwrap_or(&e.key)
            .to_string();
        (format!("disturbance.{key}"), e.reason)
    })?;
    let parsed = parsed
        .with_duration(duration)
        .map_err(|e| ("duration".to_string(), e.reason))?;
    Ok(parsed.without_swaps())
}

/// Runs every job, in parallel on all cores; rows in the jobs' order.
pub fn run(study: &Study) -> Vec<StudyRow> {
    run_with_progress(study, &|| {})
}

/// [`run`], calling `done` after each run (for a progress bar; from any of the threads).
pub fn run_with_progress(study: &Study, done: &(dyn Fn() + Sync)) -> Vec<StudyRow> {
    study
        .jobs
        .par_iter()
        .map(|job| {
            let row = run_one(job);
            done();
            row
        })
        .collect()
}

fn run_one(job: &Job) -> StudyRow {
    let m = simulate_metrics(&job.run, job.controller, &mut |_| {});
    let (rmse, iae, position_rmse) = match m {
        Some(m) => (
            [m.x.rmse, m.y.rmse, m.psi.rmse],
            [m.x.iae, m.y.iae, m.psi.iae],
            m.position.rmse,
        ),
        None => ([f64::NAN; 3], [f64::NAN; 3], f64::NAN),
    };
    StudyRow {
        label: job.label.clone(),
        scenario: job.scenario.clone(),
        controller: job.controller.name().into(),
        case: job.case.clone(),
        seed: job.seed,
        rmse,
        iae,
        position_rmse,
    }
}

/// Student's t quantile `t_{0.975, ν}`: a table to 30 degrees of freedom, a Cornish–Fisher
/// expansion beyond (within 0.002 of the exact value).
pub fn t975(dof: u64) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match dof {
        0 => f64::NAN,
        1..=30 => T[dof as usize - 1],
        _ => {
            let (z, v): (f64, f64) = (1.959_964, dof as f64);
            z + (z.powi(3) + z) / (4.0 * v)
                + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * v * v)
        }
    }
}

/// The [`Estimate`] of `values`: their mean and its 95 % interval (Student's t).
pub fn estimate(values: &[f64]) -> Estimate {
    let n = values.len() as u64;
    let mean = values.iter().sum::<f64>() / n.max(1) as f64;
    let half_width = match n {
        0 | 1 => f64::NAN,
        _ => {
            let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
            t975(n - 1) * (var / n as f64).sqrt()
        }
    };
    Estimate {
        n,
        mean,
        half_width,
    }
}

/// The summary of `rows`, groups in their first row's order.
pub fn summarize(rows: &[StudyRow]) -> Summary {
    let mut order: Vec<(String, String, String)> = Vec::new();
    let mut values: BTreeMap<(String, String, String), Vec<[f64; 7]>> = BTreeMap::new();
    let mut by_seed: BTreeMap<(String, String, String, Option<u64>), [f64; 7]> = BTreeMap::new();
    for r in rows {
        let key = (r.label.clone(), r.case.clone(), r.controller.clone());
        if !values.contains_key(&key) {
            order.push(key.clone());
        }
        values.entry(key).or_default().push(r.metrics());
        by_seed.insert(
            (
                r.label.clone(),
                r.case.clone(),
                r.controller.clone(),
                r.seed,
            ),
            r.metrics(),
        );
    }
    let estimates = |vals: &[[f64; 7]]| -> BTreeMap<String, Estimate> {
        METRICS
            .iter()
            .enumerate()
            .map(|(m, name)| {
                let v: Vec<f64> = vals.iter().map(|x| x[m]).collect();
                (name.to_string(), estimate(&v))
            })
            .collect()
    };
    let groups = order
        .iter()
        .map(|k| Group {
            label: k.0.clone(),
            case: k.1.clone(),
            controller: k.2.clone(),
            metrics: estimates(&values[k]),
        })
        .collect();
    let mut pairs: Vec<(String, String)> = Vec::new();
    for k in &order {
        if !pairs.contains(&(k.0.clone(), k.1.clone())) {
            pairs.push((k.0.clone(), k.1.clone()));
        }
    }
    let differences = pairs
        .into_iter()
        .filter_map(|(label, case)| {
            let diffs: Vec<[f64; 7]> = by_seed
                .iter()
                .filter(|((l, c, ctl, _), _)| *l == label && *c == case && ctl == "fuzzy-pid")
                .filter_map(|((l, c, _, seed), fuzzy)| {
                    let pid = by_seed.get(&(l.clone(), c.clone(), "pid".into(), *seed))?;
                    Some(std::array::from_fn(|m| fuzzy[m] - pid[m]))
                })
                .collect();
            (!diffs.is_empty()).then(|| Group {
                label,
                case,
                controller: "fuzzy-pid − pid".into(),
                metrics: estimates(&diffs),
            })
        })
        .collect();
    Summary {
        groups,
        differences,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intervals_follow_students_t() {
        let e = estimate(&[1.0, 2.0, 3.0, 4.0]);
        // mean 2.5, s = sqrt(5/3), t_{0.975,3} = 3.182
        assert_eq!(e.mean, 2.5);
        assert!((e.half_width - 3.182 * (5.0f64 / 3.0 / 4.0).sqrt()).abs() < 1e-12);
        assert!(!e.includes_zero());
        assert!(estimate(&[-1.0, 1.0, 0.5]).includes_zero());
        assert!(estimate(&[3.0]).includes_zero(), "one value: no interval");
        assert!((t975(31) - 2.040).abs() < 0.002 && (t975(120) - 1.980).abs() < 0.002);
        assert!((t975(1000) - 1.962).abs() < 0.002);
    }

    fn row(controller: &str, seed: u64, x: f64) -> StudyRow {
        StudyRow {
            label: "circular".into(),
            scenario: "circular".into(),
            controller: controller.into(),
            case: "wind".into(),
            seed: Some(seed),
            rmse: [x, 0.0, 0.0],
            iae: [x * 10.0, 0.0, 0.0],
            position_rmse: x,
        }
    }

    #[test]
    fn the_summary_follows_from_the_rows_and_pairs_by_seed() {
        let rows = vec![
            row("pid", 1, 1.0),
            row("fuzzy-pid", 1, 0.5),
            row("pid", 2, 2.0),
            row("fuzzy-pid", 2, 1.9),
            row("pid", 3, 3.0),
        ];
        let s = summarize(&rows);
        assert_eq!(s.groups.len(), 2);
        assert_eq!(s.groups[0].controller, "pid");
        assert_eq!(s.groups[0].metrics["x_rmse"].mean, 2.0);
        assert_eq!(s.groups[0].metrics["x_rmse"].n, 3);
        let d = &s.differences[0].metrics["x_rmse"];
        // Seeds 1 and 2 only: −0.5 and −0.1.
        assert_eq!(d.n, 2);
        assert!((d.mean + 0.3).abs() < 1e-12);
        assert_eq!(s.differences[0].metrics["x_iae"].mean, -3.0);
        let line = rows[0].csv_line();
        assert_eq!(
            line,
            "circular,circular,pid,wind,1,1.0,10.0,0.0,0.0,0.0,0.0,1.0"
        );
        assert_eq!(STUDY_HEADER.split(',').count(), line.split(',').count());
    }
}
