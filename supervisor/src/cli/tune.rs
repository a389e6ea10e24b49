//! `asv tune`: a controller's parameters optimised in process (`asv::offline::tune`).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use asv::offline::tune::{
    tune, tuned_scenario, TuneError, TuneOptions, TuneResult, LAMBDA_TV, MU_SATURATION,
};
use asv::output::{self, BadInput};
use asv::table::{Align, Table};
use asv_controller::ControllerKind;
use asv_node::scenario::Scenario;
use asv_run_folder::run_json::{RunInfo, Stamp};
use asv_run_folder::tune_json::TuneJson;

use super::{load_scenario, KindParser};

#[derive(Debug, clap::Args)]
#[command(
    mut_arg("out", |a| a.value_name("FILE").help(
        "Write the tuned scenario to this file (default: tuned.toml in a new folder under runs/)"
    )),
    mut_arg("force", |a| a.help("Replace --out if it exists")),
    mut_arg("quiet", |a| a.help("Print only where the tuned scenario went")),
)]
pub struct Args {
    /// Scenario to tune on (a file, or a shipped scenario's name); the tuned file is a copy of
    /// it with the tuned values.
    #[arg(value_parser = asv::shipped::scenario_path)]
    scenario: PathBuf,
    /// The law to tune: pid (the nine gains) or fuzzy-pid (also its scaling factors).
    #[arg(long, value_parser = KindParser)]
    controller: ControllerKind,
    /// Also evaluate on this scenario's trajectory (repeatable), with the same parameters.
    #[arg(long, value_name = "FILE", value_parser = asv::shipped::scenario_path)]
    also: Vec<PathBuf>,
    /// Cost evaluations at most (each simulates every trajectory once; 12 to 100000).
    // Signed, so that `--budget -5` reaches the range check rather than a parse error.
    #[arg(long, default_value_t = 200, allow_negative_numbers = true)]
    budget: i64,
    /// Seed of the swarm (0 to 2^64 − 1): the same seed gives the same file.
    #[arg(long, default_value_t = 1, allow_negative_numbers = true)]
    seed: i128,
    /// Length of every trajectory in seconds (default: each scenario's).
    #[arg(long, allow_negative_numbers = true)]
    duration: Option<f64>,
    #[command(flatten)]
    output: super::OutputArgs,
}

pub fn run(args: Args) -> Result<()> {
    let stamp = Stamp::now();
    let (scenarios, opts) = check(&args)?;
    let bar = progress_bar(
        args.output.quiet,
        opts.budget as u64,
        "tune {msg} [{bar:30}] {pos}/{len} evaluations, {per_sec}",
    );
    let started = Instant::now();
    let result = tune(&scenarios, &opts, &|n, best| {
        if let Some(pb) = &bar {
            pb.set_position(n as u64);
            pb.set_message(format!("{} · best {best:.4}", opts.kind));
        }
    })
    .map_err(|e| match e {
        TuneError::Budget(_) | TuneError::Scenarios(_) => {
            anyhow::Error::from(BadInput(e.to_string()))
        }
        TuneError::Solver(_) => e.into(),
    })?;
    let wall = started.elapsed().as_secs_f64();
    if let Some(pb) = bar {
        pb.finish_and_clear();
    }
    let text = tuned_scenario(
        scenarios[0].text(),
        &result,
        &header(&args, &scenarios, &result),
    )
    .map_err(|e| anyhow::Error::from(BadInput(e.to_string())))?;
    let json = TuneJson {
        result: result.clone(),
        lambda_total_variation: LAMBDA_TV,
        mu_saturation: MU_SATURATION,
        wall_time_s: wall,
        evaluations_per_s: result.evaluations as f64 / wall.max(1e-9),
        threads: rayon::current_num_threads(),
    };
    let written = match &args.output.out {
        Some(out) => {
            let (dir, name) = split(out)?;
            asv_files::write_file(&dir, &name, text.as_bytes())?;
            out.clone()
        }
        None => write_folder(stamp, &scenarios[0], &opts, &json, &text)?,
    };
    if args.output.quiet {
        outln!("{}", written.display());
        return Ok(());
    }
    out!("{}", table(&result));
    outln!(
        "{} evaluations in {wall:.1} s ({:.0}/s on {} threads); wrote {}",
        result.evaluations,
        json.evaluations_per_s,
        json.threads,
        written.display()
    );
    Ok(())
}

/// The flags and the scenarios, checked before anything runs.
fn check(args: &Args) -> Result<(Vec<Scenario>, TuneOptions)> {
    let budget =
        asv::offline::tune::check_budget(args.budget).map_err(|e| BadInput(e.to_string()))?;
    let seed = u64::try_from(args.seed).map_err(|_| {
        BadInput(format!(
            "--seed: must be 0 to {}, got {}",
            u64::MAX,
            args.seed
        ))
    })?;
    let mut scenarios = vec![load_scenario(&args.scenario, args.duration, &[])?];
    for p in &args.also {
        scenarios.push(load_scenario(p, args.duration, &[])?);
    }
    if let Some(out) = &args.output.out {
        if out.exists() && !args.output.force {
            return Err(BadInput(format!(
                "--out: {}: exists (pass --force to replace it)",
                out.display()
            ))
            .into());
        }
    }
    let opts = TuneOptions {
        kind: args.controller,
        budget,
        seed,
    };
    Ok((scenarios, opts))
}

/// The comment that heads the tuned file: what tuned it, on what, with which cost.
fn header(args: &Args, scenarios: &[Scenario], result: &TuneResult) -> String {
    let names: Vec<&str> = scenarios.iter().map(|s| s.name.as_str()).collect();
    format!(
        "# Tuned by `asv tune` (asv {}{}): the {} parameters of\n\
         # `{}`, optimised by particle swarm (argmin; {} particles, {} iterations,\n\
         # {} evaluations, seed {}) on the trajectories of {}.\n\
         # Cost: mean over trajectories and axes of IAE / IAE of the untuned PID, plus {LAMBDA_TV} × the\n\
         # same ratio of the commands' total variation, plus {MU_SATURATION} × the saturated fraction\n\
         # of ticks·axes (docs/tuning.md). Cost {:.4} at the start, {:.4} tuned.\n\
         # Below is the original file, but for its name, description, controller.default\n\
         # and the tuned values.\n\n",
        env!("CARGO_PKG_VERSION"),
        option_env!("ASV_GIT_COMMIT")
            .filter(|c| !c.is_empty())
            .map(|c| format!(", commit {}", &c[..c.len().min(12)]))
            .unwrap_or_default(),
        result.controller,
        args.scenario.display(),
        result.particles,
        result.iterations,
        result.evaluations,
        result.seed,
        names.join(", "),
        result.start_cost,
        result.best_cost,
    )
}

/// Without `--out`: a folder of its own under `runs/` with run.json, the scenario, tune.json
/// and tuned.toml; the path of tuned.toml.
fn write_folder(
    stamp: Stamp,
    scenario: &Scenario,
    opts: &TuneOptions,
    json: &TuneJson,
    text: &str,
) -> Result<PathBuf> {
    let dir = output::prepare_named_dir(
        stamp,
        output::Latest::Tool("tune"),
        &["tune", &scenario.name, opts.kind.name()],
    )?;
    let info = RunInfo {
        scenario: Some(asv::describe::scenario_ref(scenario)),
        controller: Some(opts.kind.name().into()),
        mode: Some("simulate".into()),
        ..asv::describe::run_info("tune", stamp, &dir)
    };
    output::describe_dir(&dir, &info, Some(scenario.text()))?;
    json.write(&dir)?;
    asv_files::write_file(&dir, "tuned.toml", text.as_bytes())?;
    Ok(dir.join("tuned.toml"))
}

fn split(path: &std::path::Path) -> Result<(PathBuf, String)> {
    let name = path
        .file_name()
        .ok_or_else(|| BadInput(format!("--out: {}: not a file name", path.display())))?
        .to_string_lossy()
        .into_owned();
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    Ok((dir, name))
}

/// The cost and each trajectory's IAE per axis, before and after.
fn table(r: &TuneResult) -> String {
    let mut t = Table::new(
        &[
            Align::Left,
            Align::Right,
            Align::Right,
            Align::Right,
            Align::Right,
        ],
        &[
            "trajectory",
            "cost",
            "IAE x [m·s]",
            "IAE y [m·s]",
            "IAE ψ [rad·s]",
        ],
    );
    for tr in &r.trajectories {
        for (label, cost, iae) in [
            ("start", tr.start_cost, tr.start_iae),
            ("tuned", tr.tuned_cost, tr.tuned_iae),
        ] {
            t.row(vec![
                format!("{} ({label})", tr.scenario),
                format!("{cost:.4}"),
                format!("{:.4}", iae[0]),
                format!("{:.4}", iae[1]),
                format!("{:.4}", iae[2]),
            ]);
        }
    }
    format!(
        "{} tuned: cost {:.4} → {:.4}\n{}",
        r.controller,
        r.start_cost,
        r.best_cost,
        t.render()
    )
}

/// A progress bar of `len` steps on stderr, only when it is a terminal and not `--quiet`.
pub(super) fn progress_bar(
    quiet: bool,
    len: u64,
    template: &str,
) -> Option<indicatif::ProgressBar> {
    (!quiet && std::io::IsTerminal::is_terminal(&std::io::stderr())).then(|| {
        let pb = indicatif::ProgressBar::new(len);
        pb.set_style(
            indicatif::ProgressStyle::with_template(template)
                .expect("a valid template")
                .progress_chars("=> "),
        );
        pb
    })
}
