//! `asv replay`: a recorded run's states fed open loop to a controller, its commands written
//! beside the recorded ones.

use std::io::{BufReader, BufWriter};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use asv::offline::replay::{
    replay_into, ExternalLaw, Law, ReplayError, ReplayFormat, ReplaySummary, Summarizer,
};
use asv::output::{self, BadInput, OutPlan, REPLAY_CSV};
use asv::table::{Align, Table};
use asv_controller::ControllerKind;
use asv_files::read::{open_regular, Links};
use asv_node::scenario::Scenario;
use asv_run_folder::record::{read_rows, LogReadError, RowWriter};
use asv_run_folder::replay_json::ReplayJson;
use asv_run_folder::run_json::{RunInfo, SCENARIO_COPY};

use super::KindParser;

#[derive(Debug, clap::Args)]
#[command(mut_arg("out", |a| a.help(
    "Output folder (default: runs/<UTC time>_replay_<scenario>_<controller>)"
)))]
pub struct Args {
    /// A run folder (with log.csv, and scenario.toml unless --scenario is given).
    dir: PathBuf,
    /// Replay this built-in controller from tick 0 instead of the run's own controllers.
    #[arg(long, value_parser = KindParser, conflicts_with = "controller_bin")]
    controller: Option<ControllerKind>,
    /// Replay this controller binary (one over asv-node) from tick 0.
    #[arg(long, value_name = "PATH")]
    controller_bin: Option<PathBuf>,
    /// The scenario of the run (default: DIR/scenario.toml, the copy the run kept).
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// Exit 1 when a replayed command differs from the recorded one by more than this on any
    /// axis (N, N, N·m); 0 asks for the same commands to the bit.
    #[arg(long, value_name = "ABS", allow_negative_numbers = true)]
    tolerance: Option<f64>,
    #[command(flatten)]
    output: super::OutputArgs,
}

/// The run folder to replay: its log, its scenario and its controller timeline, checked
/// before any folder of ours is made.
struct Source {
    log_path: PathBuf,
    log_file: std::fs::File,
    scenario_path: PathBuf,
    scenario: Scenario,
    timeline: Option<Vec<asv_run_folder::run_json::TimelineEntry>>,
    /// The ticks the plant skipped (`timing.csv`; none without one: `asv simulate` skips none).
    skipped: Vec<u64>,
}

impl Source {
    fn open(args: &Args) -> Result<Self> {
        // Resolved now, so that the folder replayed is the one named at the start.
        let source = std::fs::canonicalize(&args.dir)
            .map_err(|e| BadInput(format!("{}: {e}", args.dir.display())))?;
        let log_path = source.join("log.csv");
        let log_file = match open_regular(&log_path, Links::Refuse) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(BadInput(format!(
                    "{}: not a finished run folder (no log.csv)",
                    args.dir.display()
                ))
                .into())
            }
            Err(e) => return Err(BadInput(format!("{}: {e}", log_path.display())).into()),
        };
        let scenario_path = args
            .scenario
            .clone()
            .unwrap_or_else(|| source.join(SCENARIO_COPY));
        if args.scenario.is_none() && !scenario_path.exists() {
            return Err(BadInput(format!(
                "{}: no {SCENARIO_COPY} (a folder written before runs kept their scenario); give --scenario FILE",
                args.dir.display()
            ))
            .into());
        }
        let scenario = Scenario::load(&scenario_path).map_err(BadInput::from)?;
        let timeline = match source.join(asv_run_folder::run_json::RUN_JSON).exists() {
            true => Some(
                RunInfo::read(&source)
                    .map_err(BadInput)?
                    .controller_timeline,
            ),
            false => None,
        };
        Ok(Self {
            log_path,
            log_file,
            scenario_path,
            scenario,
            timeline,
            skipped: skipped_ticks(&source)?,
        })
    }

    /// Without `--controller` or `--controller-bin` the run's own laws are replayed: each
    /// must be built in.
    fn check_recorded_laws(&self, args: &Args) -> Result<()> {
        let (None, None, Some(t)) = (&args.controller, &args.controller_bin, &self.timeline) else {
            return Ok(());
        };
        match t.iter().find(|e| {
            let name = e.controller.split('#').next().unwrap_or_default();
            ControllerKind::from_name(name).is_none()
        }) {
            Some(e) => Err(BadInput(format!(
                "{}: the run's controller `{}` is not built in; replay it with --controller-bin PATH (its binary), or try --controller KIND",
                args.dir.display(),
                e.controller
            ))
            .into()),
            None => Ok(()),
        }
    }
}

pub fn run(args: Args) -> Result<()> {
    if let Some(t) = args.tolerance {
        if !(t.is_finite() && t >= 0.0) {
            return Err(
                BadInput(format!("--tolerance: must be a finite number ≥ 0, got {t}")).into(),
            );
        }
    }
    let mut source = Source::open(&args)?;
    source.check_recorded_laws(&args)?;
    let mut external = match &args.controller_bin {
        Some(p) => {
            let bin = asv::live::swap::controller_bin(p, "--controller-bin")?;
            Some(ExternalLaw::start(&bin, &source.scenario_path).map_err(bad_or_fail)?)
        }
        None => None,
    };
    let who = match (&args.controller, &external) {
        (Some(k), _) => k.name().to_string(),
        (None, Some(e)) => asv_controller::Controller::name(e).to_string(),
        (None, None) => "recorded".into(),
    };
    let scenario = &source.scenario;
    let plan = OutPlan::check(
        args.output.out.clone(),
        args.output.force,
        output::Latest::Tool("replay"),
        &["replay", &scenario.name, &who],
    )?;
    let dir = plan.create()?;
    let info = RunInfo {
        scenario: Some(asv::describe::scenario_ref(scenario)),
        controller: Some(who.clone()),
        mode: Some("replay".into()),
        ..asv::describe::run_info("replay", plan.stamp(), &dir)
    };
    output::describe_dir(&dir, &info, Some(scenario.text()))?;
    let law = match (args.controller, external.as_mut()) {
        (Some(kind), _) => Law::Kind(kind),
        (None, Some(e)) => Law::Other(e),
        (None, None) => Law::Recorded(source.timeline.take()),
    };
    let result = replay_to_csv(source, law, &dir);
    if let Some(e) = external.take() {
        e.finish().map_err(bad_or_fail)?;
    }
    let s = result?;
    ReplayJson {
        source: args.dir.display().to_string(),
        summary: s.clone(),
        tolerance: args.tolerance,
    }
    .write(&dir)?;
    asv_files::commit(&dir, REPLAY_CSV)?;
    finish(&args, &dir, &s)
}

/// Replays the source's log through `law` into `DIR/replay.csv.partial`; the summary.
fn replay_to_csv(source: Source, law: Law<'_>, dir: &Path) -> Result<ReplaySummary> {
    let rows = read_rows(BufReader::with_capacity(1 << 16, source.log_file));
    let (csv_path, csv_file) = asv_files::create_partial(dir, REPLAY_CSV)?;
    let mut csv = RowWriter::<_, ReplayFormat>::new(BufWriter::with_capacity(1 << 16, csv_file))
        .with_context(|| format!("{}: writing", csv_path.display()))?;
    let mut summary = Summarizer::default();
    let log_name = source.log_path.display().to_string();
    replay_into(
        &source.scenario,
        rows.map(|r| {
            r.map_err(|e| match e {
                LogReadError::Line { .. } => ReplayError::BadLog(format!("{log_name}: {e}")),
                LogReadError::Io(_) => ReplayError::Io(format!("{log_name}: {e}")),
            })
        }),
        law,
        &source.skipped,
        &mut |row| {
            summary.push(row);
            csv.row(row)
                .map_err(|e| ReplayError::Io(format!("{}: {e}", csv_path.display())))
        },
    )
    .map_err(bad_or_fail)?;
    csv.finish()
        .and_then(|w| w.into_inner().map_err(|e| e.into_error()))
        .and_then(|f| f.sync_all())
        .with_context(|| format!("{}: writing", csv_path.display()))?;
    Ok(summary.finish())
}

/// The ticks `DIR/timing.csv` says the plant skipped, in order; none without the file.
fn skipped_ticks(dir: &Path) -> Result<Vec<u64>> {
    use asv_run_folder::record::{TimingReader, Verdict};
    let path = dir.join(asv::output::TIMING_CSV);
    let file = match open_regular(&path, Links::Refuse) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(BadInput(format!("{}: {e}", path.display())).into()),
    };
    let mut skipped = Vec::new();
    for t in TimingReader::new(BufReader::new(file)) {
        let t = t.map_err(|e| BadInput(format!("{}: {e}", path.display())))?;
        if t.verdict == Verdict::Skipped {
            skipped.push(t.tick);
        }
    }
    Ok(skipped)
}

/// Says what was written, and fails when `--tolerance` is exceeded.
fn finish(args: &Args, dir: &Path, s: &ReplaySummary) -> Result<()> {
    match args.output.quiet {
        true => outln!("{}", dir.display()),
        false => {
            out!("{}", table(&args.dir, s));
            outln!("wrote {}", dir.display());
        }
    }
    if let Some(t) = args.tolerance {
        let worst =
            (0..3).max_by(|&a, &b| s.max_abs_difference[a].total_cmp(&s.max_abs_difference[b]));
        if let Some(i) = worst.filter(|&i| s.max_abs_difference[i] > t) {
            anyhow::bail!(
                "the replayed commands differ from the recorded ones by up to {} on {} (more than --tolerance {t}), first at tick {}",
                s.max_abs_difference[i],
                ["tau_x", "tau_y", "tau_psi"][i],
                s.first_difference.unwrap_or(0)
            );
        }
    }
    Ok(())
}

/// A mismatch of the folder and the scenario, a log that is not a run's, or an unreplayable
/// controller, is bad input.
fn bad_or_fail(e: ReplayError) -> anyhow::Error {
    match e {
        ReplayError::Mismatch(m) | ReplayError::Unsupported(m) | ReplayError::BadLog(m) => {
            BadInput(m).into()
        }
        ReplayError::Io(m) => anyhow::anyhow!(m),
    }
}

/// The summary as a table: per axis the largest and RMS difference, then the verdict.
fn table(source: &Path, s: &asv::offline::replay::ReplaySummary) -> String {
    let mut t = Table::new(
        &[Align::Left, Align::Right, Align::Right],
        &["axis", "max |Δτ|", "RMS Δτ"],
    );
    for (i, (axis, unit)) in [("x", "N"), ("y", "N"), ("ψ", "N·m")].iter().enumerate() {
        let number = |v: f64| match v {
            0.0 => "0".to_string(),
            v => format!("{v:.4e}"),
        };
        t.row(vec![
            format!("{axis} [{unit}]"),
            number(s.max_abs_difference[i]),
            number(s.rms_difference[i]),
        ]);
    }
    let verdict = match s.first_difference {
        None => format!(
            "identical to the recorded commands on all {} ticks",
            s.ticks
        ),
        Some(k) => format!(
            "differs on {} of {} ticks, first at tick {k}",
            s.ticks - s.identical_ticks,
            s.ticks
        ),
    };
    format!(
        "replay of {} ({}) by {}\n{}{verdict}\n",
        source.display(),
        s.recorded,
        s.replayed,
        t.render()
    )
}
