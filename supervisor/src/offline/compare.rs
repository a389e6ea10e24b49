//! `asv compare SCENARIO`: the paper's comparison (Tables 8 and 9) of PID and Fuzzy-PID on one
//! scenario, run in process, with the paper's published values beside ours.
//!
//! Writes `out/pid/` and `out/fuzzy-pid/` (each `log.csv` and `metrics.json`, exactly what
//! `asv simulate` writes), `out/compare.json` and the overlaid figures in `out/plots/`.

use std::fs;
use std::os::unix::fs::DirBuilderExt;
use std::path::{Path, PathBuf};

use asv_controller::ControllerKind;
use serde::Serialize;

use crate::offline::report::{report, ReportError};
use crate::output::RunOutput;
use crate::sim::{simulate_into, SimOptions};
use asv_node::scenario::Scenario;
use asv_run_folder::json::write as write_json;
use asv_run_folder::metrics_json::{AxisMetrics, Metrics};

/// Why a comparison could not be made.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// A folder or file under `out` could not be written.
    #[error("{}: cannot write: {reason}", path.display())]
    Write {
        /// The folder or file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The figures could not be drawn.
    #[error("drawing the figures: {0}")]
    Report(#[from] ReportError),
}

/// One controller's values on one axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AxisValues {
    /// RMSE (paper eq. 16).
    pub rmse: f64,
    /// IAE (paper eq. 17).
    pub iae: f64,
    /// Control smoothness: total variation `Σ|τ_k − τ_{k−1}|` of this axis' command.
    pub total_variation: f64,
    /// Mean error over the last 20 % of the run (signed).
    pub final_bias: f64,
}

impl From<&AxisMetrics> for AxisValues {
    fn from(m: &AxisMetrics) -> Self {
        Self {
            rmse: m.rmse,
            iae: m.iae,
            total_variation: m.total_variation,
            final_bias: m.final_bias,
        }
    }
}

/// Fuzzy-PID against PID in %, `100·(fuzzy − pid)/pid`: negative means Fuzzy-PID is better.
/// `null` where the PID's value is zero.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AxisChange {
    /// Change of RMSE, %.
    pub rmse: Option<f64>,
    /// Change of IAE, %.
    pub iae: Option<f64>,
    /// Change of the commands' total variation, %.
    pub total_variation: Option<f64>,
    /// Change of the final bias' magnitude `|final_bias|`, %.
    pub final_bias_abs: Option<f64>,
}

/// Both controllers on one axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AxisComparison {
    /// Fixed-gain PID.
    pub pid: AxisValues,
    /// Fuzzy-PID.
    pub fuzzy_pid: AxisValues,
    /// Fuzzy-PID against PID.
    pub change_percent: AxisChange,
}

impl AxisComparison {
    fn new(pid: &AxisMetrics, fuzzy: &AxisMetrics) -> Self {
        Self {
            pid: pid.into(),
            fuzzy_pid: fuzzy.into(),
            change_percent: AxisChange {
                rmse: change_percent(pid.rmse, fuzzy.rmse),
                iae: change_percent(pid.iae, fuzzy.iae),
                total_variation: change_percent(pid.total_variation, fuzzy.total_variation),
                final_bias_abs: change_percent(pid.final_bias.abs(), fuzzy.final_bias.abs()),
            },
        }
    }
}

/// `100·(fuzzy − pid)/pid`, or `None` when `pid` is zero or either value is not finite.
pub fn change_percent(pid: f64, fuzzy: f64) -> Option<f64> {
    let c = 100.0 * (fuzzy - pid) / pid;
    (pid != 0.0 && c.is_finite()).then_some(c)
}

/// RMSE and IAE as the paper's tables give them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PaperAxisValues {
    /// RMSE.
    pub rmse: f64,
    /// IAE.
    pub iae: f64,
}

/// Change in % computed from the paper's values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PaperAxisChange {
    /// Change of RMSE, %.
    pub rmse: Option<f64>,
    /// Change of IAE, %.
    pub iae: Option<f64>,
}

/// One axis of the paper's table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PaperAxis {
    /// The paper's PID.
    pub pid: PaperAxisValues,
    /// The paper's Fuzzy-PID.
    pub fuzzy_pid: PaperAxisValues,
    /// Fuzzy-PID against PID, from the paper's values.
    pub change_percent: PaperAxisChange,
}

/// The paper's published values (its Table 8 or 9) for the matching trajectory. These are the
/// paper's numbers, not ours: its trajectory sizes and speeds are not published, so they are
/// not comparable in absolute terms, only in the direction of each change.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PaperValues {
    /// Always `"the paper's published values, not ours"`.
    pub note: &'static str,
    /// `"Table 8 (circular trajectory)"` or `"Table 9 (lemniscate trajectory)"`.
    pub source: &'static str,
    /// `circular` or `lemniscate`.
    pub trajectory: &'static str,
    /// North axis.
    pub x: PaperAxis,
    /// East axis.
    pub y: PaperAxis,
    /// Heading.
    pub psi: PaperAxis,
}

/// The run folders and figures, relative to the comparison's folder.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ComparisonFiles {
    /// The PID run: `pid`.
    pub pid: String,
    /// The Fuzzy-PID run: `fuzzy-pid`.
    pub fuzzy_pid: String,
    /// The figures, e.g. `plots/path.svg`.
    pub plots: Vec<String>,
}

/// `compare.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// Scenario name.
    pub scenario: String,
    /// Run length, s (ticks × dt).
    pub duration_s: f64,
    /// Ticks per run.
    pub ticks: u64,
    /// North axis.
    pub x: AxisComparison,
    /// East axis.
    pub y: AxisComparison,
    /// Heading (errors wrapped).
    pub psi: AxisComparison,
    /// The paper's Table 8 (scenario names starting with `circular`) or Table 9 (`lemniscate`);
    /// `null` for any other scenario.
    pub paper: Option<PaperValues>,
    /// What was written.
    pub files: ComparisonFiles,
}

/// Runs PID and Fuzzy-PID on `scenario` in process and writes `out/pid/`, `out/fuzzy-pid/`,
/// `out/compare.json` and `out/plots/` (created if missing; existing files are replaced).
pub fn compare(scenario: &Scenario, out: &Path) -> Result<Comparison, CompareError> {
    let kinds = [ControllerKind::Pid, ControllerKind::FuzzyPid];
    // The two runs are independent and pure: one thread each, each streaming its log.
    let results = std::thread::scope(|s| {
        kinds
            .map(|kind| s.spawn(move || run_one(scenario, kind, &out.join(kind.name()))))
            .map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
    });
    let mut dirs = Vec::new();
    let mut metrics = Vec::new();
    for (kind, m) in kinds.iter().zip(results) {
        dirs.push(out.join(kind.name()));
        metrics.push(m?);
    }
    let plots_dir = out.join("plots");
    let plots = report(&dirs, &plots_dir)?;
    let mut c = comparison(&scenario.name, &metrics[0], &metrics[1]);
    c.files.plots = plots
        .iter()
        .map(|p| {
            p.strip_prefix(out)
                .unwrap_or(p)
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    let path = out.join("compare.json");
    write_json(&path, &c).map_err(|e| CompareError::Write {
        path: path.clone(),
        reason: e.cause.to_string(),
    })?;
    Ok(c)
}

/// Simulates one controller into `dir` (created 0700 if missing; its run files replaced),
/// as `asv simulate` writes a run folder.
fn run_one(scenario: &Scenario, kind: ControllerKind, dir: &Path) -> Result<Metrics, CompareError> {
    let write = |e: &dyn std::fmt::Display| CompareError::Write {
        path: dir.to_path_buf(),
        reason: e.to_string(),
    };
    fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
        .map_err(|e| write(&e))?;
    for stale in ["log.csv.partial", "metrics.json.partial"] {
        match fs::remove_file(dir.join(stale)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(write(&e)),
            _ => {}
        }
    }
    let mut output = RunOutput::create_in(dir.to_path_buf(), scenario.dt, scenario.ticks())
        .map_err(|e| write(&e))?;
    simulate_into(scenario, &SimOptions::single(kind), &mut |r| output.push(r))
        .map_err(|e| write(&e))?;
    output
        .finish(&scenario.name, true, None)
        .map_err(|e| write(&e))?
        .ok_or_else(|| write(&"the run has no ticks"))
}

/// The comparison of two runs' metrics (no files; `files.plots` empty).
pub fn comparison(scenario: &str, pid: &Metrics, fuzzy: &Metrics) -> Comparison {
    Comparison {
        scenario: scenario.to_string(),
        duration_s: pid.duration_s,
        ticks: pid.ticks,
        x: AxisComparison::new(&pid.x, &fuzzy.x),
        y: AxisComparison::new(&pid.y, &fuzzy.y),
        psi: AxisComparison::new(&pid.psi, &fuzzy.psi),
        paper: paper_values(scenario),
        files: ComparisonFiles {
            pid: ControllerKind::Pid.name().to_string(),
            fuzzy_pid: ControllerKind::FuzzyPid.name().to_string(),
            plots: Vec::new(),
        },
    }
}

/// The paper's Table 8 (`circular…`) or Table 9 (`lemniscate…`), by scenario name.
pub fn paper_values(scenario: &str) -> Option<PaperValues> {
    // (PID RMSE, PID IAE, Fuzzy-PID RMSE, Fuzzy-PID IAE) for x, y, ψ, copied from the paper.
    type Table = [[f64; 4]; 3];
    const TABLE_8: Table = [
        [2.616284, 53.225904, 2.597192, 50.600787],
        [1.139514, 26.534804, 1.119295, 25.107095],
        [0.564364, 40.522358, 0.303748, 14.629701],
    ];
    const TABLE_9: Table = [
        [0.286467, 10.736777, 0.276233, 9.013106],
        [0.83173, 18.315073, 0.827149, 15.94486],
        [2.598652, 70.327672, 2.585115, 70.043016],
    ];
    let (source, trajectory, table) = if scenario.starts_with("circular") {
        ("Table 8 (circular trajectory)", "circular", TABLE_8)
    } else if scenario.starts_with("lemniscate") {
        ("Table 9 (lemniscate trajectory)", "lemniscate", TABLE_9)
    } else {
        return None;
    };
    let axis = |r: [f64; 4]| PaperAxis {
        pid: PaperAxisValues {
            rmse: r[0],
            iae: r[1],
        },
        fuzzy_pid: PaperAxisValues {
            rmse: r[2],
            iae: r[3],
        },
        change_percent: PaperAxisChange {
            rmse: change_percent(r[0], r[2]),
            iae: change_percent(r[1], r[3]),
        },
    };
    Some(PaperValues {
        note: "the paper's published values, not ours",
        source,
        trajectory,
        x: axis(table[0]),
        y: axis(table[1]),
        psi: axis(table[2]),
    })
}

fn pct(c: Option<f64>) -> String {
    c.map_or_else(|| "—".into(), |v| format!("{v:+.1}"))
}

/// A terminal table in the form of the paper's Tables 8/9 (Controller, Axis, RMSE, IAE,
/// Unit) with our values and the change in %, the paper's values in columns headed "paper";
/// then smoothness and final bias.
pub fn compare_table(c: &Comparison) -> String {
    let mut s = format!(
        "{}: PID vs Fuzzy-PID, {} s ({} ticks); change = (Fuzzy-PID − PID)/PID, negative = better\n",
        c.scenario, c.duration_s, c.ticks
    );
    let mut head = format!(
        "{:<11}{:<5}{:>12}{:>12}{:>9}{:>9}  {:<5}",
        "Controller", "Axis", "RMSE", "IAE", "ΔRMSE%", "ΔIAE%", "Unit"
    );
    if c.paper.is_some() {
        head.push_str(&format!(
            "│{:>13}{:>13}{:>14}{:>13}",
            "paper RMSE", "paper IAE", "paper ΔRMSE%", "paper ΔIAE%"
        ));
    }
    s.push_str(head.trim_end());
    s.push('\n');
    for k in 0..2 {
        for a in 0..3 {
            s.push_str(accuracy_row(c, k, a).trim_end());
            s.push('\n');
        }
    }
    s.push_str(&format!(
        "\n{:<5}{:>13}{:>13}{:>9}{:>15}{:>15}{:>9}\n",
        "Axis", "TV(τ) PID", "TV(τ) Fuzzy", "ΔTV%", "bias PID", "bias Fuzzy", "Δ|bias|%"
    ));
    for (axis, _, ac) in &table_axes(c) {
        s.push_str(&format!(
            "{:<5}{:>13.3}{:>13.3}{:>9}{:>15.6}{:>15.6}{:>9}\n",
            axis,
            ac.pid.total_variation,
            ac.fuzzy_pid.total_variation,
            pct(ac.change_percent.total_variation),
            ac.pid.final_bias,
            ac.fuzzy_pid.final_bias,
            pct(ac.change_percent.final_bias_abs),
        ));
    }
    match &c.paper {
        Some(p) => s.push_str(&format!(
            "paper: {} — {};\n       its trajectory sizes and speeds are not published: \
             compare directions, not magnitudes\n",
            p.source, p.note
        )),
        None => s.push_str(&format!(
            "paper: no published values for scenario `{}` (Table 8 is circular…, Table 9 \
             lemniscate…)\n",
            c.scenario
        )),
    }
    s
}

/// The table's axes in order, each with its unit and comparison.
fn table_axes(c: &Comparison) -> [(&'static str, &'static str, &AxisComparison); 3] {
    [("x", "m", &c.x), ("y", "m", &c.y), ("ψ", "rad", &c.psi)]
}

/// The changes in % of RMSE and IAE for controller row `k`: blank on the PID's rows (the
/// change is the Fuzzy-PID's against it).
fn changes(k: usize, rmse: Option<f64>, iae: Option<f64>) -> (String, String) {
    if k == 0 {
        (String::new(), String::new())
    } else {
        (pct(rmse), pct(iae))
    }
}

/// Row `a` (axis) of controller `k` (0: PID, 1: Fuzzy-PID) of the accuracy table, with the
/// paper's columns when it has values; not yet trimmed.
fn accuracy_row(c: &Comparison, k: usize, a: usize) -> String {
    let name = ["PID", "Fuzzy-PID"][k];
    let (axis, unit, ac) = table_axes(c)[a];
    let v = if k == 0 { ac.pid } else { ac.fuzzy_pid };
    let (dr, di) = changes(k, ac.change_percent.rmse, ac.change_percent.iae);
    let mut line = format!(
        "{:<11}{:<5}{:>12.6}{:>12.4}{:>9}{:>9}  {:<5}",
        if a == 0 { name } else { "" },
        axis,
        v.rmse,
        v.iae,
        dr,
        di,
        unit
    );
    if let Some(paper) = &c.paper {
        let p = [&paper.x, &paper.y, &paper.psi][a];
        let pv = if k == 0 { p.pid } else { p.fuzzy_pid };
        let (pr, pi) = changes(k, p.change_percent.rmse, p.change_percent.iae);
        line.push_str(&format!(
            "│{:>13.6}{:>13.6}{:>14}{:>13}",
            pv.rmse, pv.iae, pr, pi
        ));
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::Value;

    fn scenario(duration: f64) -> Scenario {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/circular.toml");
        Scenario::load(&path)
            .expect("the shipped scenario loads")
            .with_duration(duration)
            .expect("a valid duration")
    }

    fn json(path: &Path) -> Value {
        let text =
            fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
    }

    fn num(v: &Value, path: &[&str]) -> f64 {
        let mut v = v;
        for k in path {
            v = &v[*k];
        }
        v.as_f64()
            .unwrap_or_else(|| panic!("{path:?} is not a number: {v}"))
    }

    #[test]
    fn compare_json_holds_both_runs_metrics_and_the_papers_table_8() {
        let tmp = tempfile::tempdir().expect("temp dir");
        let out = tmp.path().join("cmp");
        let c = compare(&scenario(10.0), &out).expect("compare");
        let cj = json(&out.join("compare.json"));
        let pid = json(&out.join("pid/metrics.json"));
        let fuzzy = json(&out.join("fuzzy-pid/metrics.json"));
        assert_eq!(pid["controller"], "pid");
        assert_eq!(fuzzy["controller"], "fuzzy-pid");
        assert_eq!(cj["scenario"], "circular");
        assert_eq!(num(&cj, &["ticks"]), 1000.0);
        assert_eq!(num(&cj, &["duration_s"]), num(&pid, &["duration_s"]));
        for axis in ["x", "y", "psi"] {
            for field in ["rmse", "iae", "total_variation", "final_bias"] {
                let p = num(&pid, &[axis, field]);
                let f = num(&fuzzy, &[axis, field]);
                assert_eq!(num(&cj, &[axis, "pid", field]), p, "{axis}.pid.{field}");
                assert_eq!(
                    num(&cj, &[axis, "fuzzy_pid", field]),
                    f,
                    "{axis}.fuzzy_pid.{field}"
                );
                let change = if field == "final_bias" {
                    100.0 * (f.abs() - p.abs()) / p.abs()
                } else {
                    100.0 * (f - p) / p
                };
                let key = if field == "final_bias" {
                    "final_bias_abs"
                } else {
                    field
                };
                let got = num(&cj, &[axis, "change_percent", key]);
                assert!(
                    (got - change).abs() < 1e-9,
                    "{axis}.{key}: {got} vs {change}"
                );
            }
        }
        // The returned value is what was written.
        assert_eq!(
            serde_json::to_value(&c).expect("serialises"),
            cj,
            "compare() returns compare.json"
        );
        // The paper's Table 8, labelled as the paper's.
        let paper = &cj["paper"];
        assert_eq!(paper["source"], "Table 8 (circular trajectory)");
        assert!(paper["note"]
            .as_str()
            .is_some_and(|n| n.contains("paper's")));
        assert_eq!(num(paper, &["x", "pid", "rmse"]), 2.616284);
        assert_eq!(num(paper, &["psi", "pid", "iae"]), 40.522358);
        assert_eq!(num(paper, &["psi", "fuzzy_pid", "rmse"]), 0.303748);
        assert_eq!(num(paper, &["psi", "fuzzy_pid", "iae"]), 14.629701);
        // The paper's own headline: heading RMSE −46 %, IAE −64 %.
        assert_eq!(
            num(paper, &["psi", "change_percent", "rmse"]).round(),
            -46.0
        );
        assert_eq!(num(paper, &["psi", "change_percent", "iae"]).round(), -64.0);
        // Both run folders and the overlaid figures.
        for f in [
            "pid/log.csv",
            "fuzzy-pid/log.csv",
            "plots/path.png",
            "plots/gains.svg",
        ] {
            assert!(out.join(f).is_file(), "{f} missing");
        }
        assert_eq!(cj["files"]["pid"], "pid");
        assert_eq!(cj["files"]["fuzzy_pid"], "fuzzy-pid");
        let plots: Vec<&str> = cj["files"]["plots"]
            .as_array()
            .expect("a list")
            .iter()
            .filter_map(Value::as_str)
            .collect();
        assert_eq!(plots.len(), 10, "{plots:?}");
        assert!(plots.contains(&"plots/errors.png"), "{plots:?}");
        let svg = fs::read_to_string(out.join("plots/errors.svg")).expect("errors.svg");
        assert!(svg.contains("pid / circular") && svg.contains("fuzzy-pid / circular"));

        let table = compare_table(&c);
        for s in [
            "Controller",
            "Axis",
            "RMSE",
            "IAE",
            "paper RMSE",
            "paper IAE",
            "Fuzzy-PID",
        ] {
            assert!(table.contains(s), "table lacks `{s}`:\n{table}");
        }
        assert!(
            table.contains("2.616284") && table.contains("14.629701"),
            "{table}"
        );
        assert!(table.contains(&format!("{:.6}", c.x.pid.rmse)), "{table}");
        assert!(
            table.contains(&format!("{:.6}", c.psi.fuzzy_pid.rmse)),
            "{table}"
        );
        let change = c.psi.change_percent.rmse.expect("PID ψ RMSE is not zero");
        assert!(table.contains(&format!("{change:+.1}")), "{table}");
    }

    #[test]
    fn other_scenarios_have_no_paper_values() {
        let tmp = tempfile::tempdir().expect("temp dir");
        let mut s = scenario(1.0);
        s.name = "harbour".into();
        let c = compare(&s, tmp.path()).expect("compare");
        assert!(c.paper.is_none());
        let cj = json(&tmp.path().join("compare.json"));
        assert!(cj["paper"].is_null(), "{}", cj["paper"]);
        assert_eq!(
            json(&tmp.path().join("pid/metrics.json"))["scenario"],
            "harbour"
        );
        let table = compare_table(&c);
        assert!(!table.contains("paper RMSE"), "{table}");
        assert!(
            table.contains("no published values for scenario `harbour`"),
            "{table}"
        );
    }

    #[test]
    fn paper_tables_are_chosen_by_name() {
        let c = paper_values("circular-tuned").expect("circular…");
        assert_eq!(c.trajectory, "circular");
        assert_eq!(c.y.fuzzy_pid.iae, 25.107095);
        let l = paper_values("lemniscate").expect("lemniscate…");
        assert_eq!(l.source, "Table 9 (lemniscate trajectory)");
        assert_eq!(l.x.pid.rmse, 0.286467);
        assert_eq!(l.y.pid.rmse, 0.83173);
        assert_eq!(l.y.fuzzy_pid.iae, 15.94486);
        assert_eq!(l.psi.fuzzy_pid.iae, 70.043016);
        assert!(paper_values("my-circular").is_none());
        assert!(paper_values("").is_none());
    }

    #[test]
    fn change_is_relative_to_pid() {
        assert_eq!(change_percent(2.0, 1.0), Some(-50.0));
        assert_eq!(change_percent(1.0, 1.5), Some(50.0));
        assert_eq!(change_percent(0.0, 1.0), None);
        assert_eq!(change_percent(0.0, 0.0), None);
    }
}
