//! `asv compare`: PID against Fuzzy-PID in process.

use std::path::PathBuf;

use anyhow::Result;
use asv::output::{self, BadInput};
use asv_node::scenario::Scenario;
use asv_run_folder::run_json::RunInfo;

use super::with_overrides;

// Not the shared scenario arguments: no controller, no swaps, and another default folder.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario file, or a shipped scenario's name (circular, lemniscate, …).
    #[arg(value_parser = asv::shipped::scenario_path)]
    scenario: PathBuf,
    /// Run length in seconds (default: the scenario's).
    #[arg(long, allow_negative_numbers = true)]
    duration: Option<f64>,
    /// Output folder (default: runs/<UTC time>_compare_<scenario>, linked as
    /// runs/latest-compare), as for every command: missing or empty, or --force.
    #[command(flatten)]
    output: super::OutputArgs,
}

/// Runs both controllers on the scenario and prints the paper's tables.
pub fn run(args: Args) -> Result<()> {
    // Each controller runs alone: the file's swaps do not apply, so they cannot make a
    // shorter --duration impossible.
    let loaded = Scenario::load(&args.scenario).map_err(BadInput::from)?;
    let scenario = with_overrides(loaded.without_swaps(), args.duration, &[])?;
    let plan = output::OutPlan::check(
        args.output.out.clone(),
        args.output.force,
        output::Latest::Tool("compare"),
        &["compare", &scenario.name],
    )?;
    let stamp = plan.stamp();
    let out = plan.create()?;
    let c = asv::offline::compare::compare(&scenario, &out)?;
    let info = RunInfo {
        scenario: Some(asv::describe::scenario_ref(&scenario)),
        mode: Some("simulate".into()),
        ..asv::describe::run_info("compare", stamp, &out)
    };
    output::describe_dir(&out, &info, Some(scenario.text()))?;
    if args.output.quiet {
        outln!("{}", out.display());
    } else {
        out!("{}", asv::offline::compare::compare_table(&c));
        outln!("wrote {}", out.display());
    }
    Ok(())
}
