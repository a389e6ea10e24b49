//! `asv compare`: PID against Fuzzy-PID in process.

use std::path::PathBuf;

use anyhow::Result;
use asv::output::{self, BadInput};
use asv::scenario::Scenario;

use super::with_overrides;

// Not the shared scenario arguments: no controller, no swaps, and another default folder.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario file.
    scenario: PathBuf,
    /// Run length in seconds (default: the scenario's).
    #[arg(long, allow_negative_numbers = true)]
    duration: Option<f64>,
    /// Output folder (default: runs/compare-<scenario>-<n>).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Runs both controllers on the scenario and prints the paper's tables.
pub fn run(args: Args) -> Result<()> {
    // Each controller runs alone: the file's swaps do not apply, so they cannot make a
    // shorter --duration impossible.
    let loaded = Scenario::load(&args.scenario).map_err(BadInput::from)?;
    let scenario = with_overrides(loaded.without_swaps(), args.duration, &[])?;
    let out = match args.out {
        Some(o) => o,
        None => output::prepare_named_dir(&format!("compare-{}", scenario.name))?,
    };
    let c = asv::compare::compare(&scenario, &out)?;
    print!("{}", asv::compare::compare_table(&c));
    println!("wrote {}", out.display());
    Ok(())
}
