//! `asv study`: the matrix of a study spec, simulated in process (`asv::offline::study`).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use asv::offline::study::{Estimate, Group, Summary, METRICS, STUDY_HEADER};
use asv::output::{self, BadInput};
use asv::table::{Align, Table};
use asv_run_folder::run_json::RunInfo;
use asv_run_folder::summary_json::SummaryJson;

/// The largest spec file read.
const MAX_SPEC_BYTES: u64 = 1 << 20;

#[derive(Debug, clap::Args)]
#[command(mut_arg("out", |a| a.help("Output folder (default: runs/<UTC time>_study_<name>)")))]
pub struct Args {
    /// The study spec (TOML), e.g. studies/paper.toml.
    spec: PathBuf,
    #[command(flatten)]
    output: super::OutputArgs,
}

pub fn run(args: Args) -> Result<()> {
    let text = read_spec(&args.spec)?;
    let study =
        asv::offline::study::parse(&args.spec, &text).map_err(|e| BadInput(e.to_string()))?;
    let plan = output::OutPlan::check(
        args.output.out.clone(),
        args.output.force,
        output::Latest::Tool("study"),
        &["study", &study.name],
    )?;
    let started = Instant::now();
    let bar = super::tune::progress_bar(
        args.output.quiet,
        study.jobs.len() as u64,
        "study [{bar:30}] {pos}/{len} runs, {per_sec}, {eta} left",
    );
    let rows = asv::offline::study::run_with_progress(&study, &|| {
        if let Some(pb) = &bar {
            pb.inc(1);
        }
    });
    if let Some(pb) = bar {
        pb.finish_and_clear();
    }
    let wall = started.elapsed().as_secs_f64();
    let summary = asv::offline::study::summarize(&rows);
    let dir = plan.create()?;
    let mut csv = String::with_capacity(rows.len() * 128);
    csv.push_str(STUDY_HEADER);
    csv.push('\n');
    for r in &rows {
        csv.push_str(&r.csv_line());
        csv.push('\n');
    }
    asv_files::write_file(&dir, "study.toml", text.as_bytes())?;
    let info = RunInfo {
        mode: Some("simulate".into()),
        ..asv::describe::run_info("study", plan.stamp(), &dir)
    };
    output::describe_dir(&dir, &info, None)?;
    SummaryJson {
        name: study.name.clone(),
        runs: rows.len(),
        wall_time_s: wall,
        threads: rayon::current_num_threads(),
        summary: summary.clone(),
    }
    .write(&dir)?;
    asv::offline::report::study_plot(&rows, &summary, &dir)?;
    asv_files::write_file(&dir, "study.csv", csv.as_bytes())?;
    if args.output.quiet {
        outln!("{}", dir.display());
        return Ok(());
    }
    out!("{}", table(&summary));
    outln!(
        "{} runs in {wall:.1} s on {} threads; wrote {}",
        rows.len(),
        rayon::current_num_threads(),
        dir.display()
    );
    Ok(())
}

fn read_spec(path: &std::path::Path) -> Result<String> {
    asv_files::read::read_text(path, MAX_SPEC_BYTES, asv_files::read::Links::Follow)
        .map_err(|why| BadInput(format!("{}: (file): {why}", path.display())).into())
}

/// `mean ± half-width`, and a `*` where the interval excludes 0 (differences).
fn cell(e: &Estimate, difference: bool) -> String {
    let star = if difference && !e.includes_zero() {
        " *"
    } else {
        ""
    };
    match e.half_width.is_finite() {
        true => format!("{} ± {}{star}", number(e.mean), number(e.half_width)),
        false => number(e.mean),
    }
}

/// Four decimals, or three significant digits with an exponent below 0.01 (so that a small
/// difference does not read as 0).
fn number(v: f64) -> String {
    match v.abs() {
        a if a == 0.0 || a >= 0.01 => format!("{v:.4}"),
        _ => format!("{v:.2e}"),
    }
}

/// Means (and paired differences, starred where the 95 % interval excludes 0) per path and
/// case.
fn table(s: &Summary) -> String {
    let shown = ["x_rmse", "y_rmse", "psi_rmse", "x_iae", "y_iae", "psi_iae"];
    let mut t = Table::new(
        &[[Align::Left; 3].as_slice(), &[Align::Right; 7]].concat(),
        &[
            "path",
            "case",
            "controller",
            "n",
            "x RMSE [m]",
            "y RMSE [m]",
            "ψ RMSE [rad]",
            "x IAE [m·s]",
            "y IAE [m·s]",
            "ψ IAE [rad·s]",
        ],
    );
    let mut push = |g: &Group, difference: bool| {
        let n = g.metrics.get(METRICS[0]).map_or(0, |e| e.n);
        let mut cells = vec![
            g.label.clone(),
            g.case.clone(),
            g.controller.clone(),
            n.to_string(),
        ];
        for m in shown {
            cells.push(
                g.metrics
                    .get(m)
                    .map_or(String::new(), |e| cell(e, difference)),
            );
        }
        t.row(cells);
    };
    for d in &s.differences {
        for g in s
            .groups
            .iter()
            .filter(|g| g.label == d.label && g.case == d.case)
        {
            push(g, false);
        }
        push(d, true);
    }
    format!(
        "{}mean ± 95 % interval (Student's t); * the interval of fuzzy-pid − pid excludes 0\n",
        t.render()
    )
}
