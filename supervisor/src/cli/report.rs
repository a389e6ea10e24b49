//! `asv report`: plots of run folders.

use std::path::PathBuf;

use anyhow::Result;
use asv::output;
use asv::run_info::{RunInfo, Stamp};

use super::draw_plots;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Run folders (each with log.csv, metrics.json, optionally timing.json and timing.csv).
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Output folder (default: DIR/plots for one folder, runs/<UTC time>_report for several).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Draws the plots of one run, or of several overlaid.
pub fn run(args: Args) -> Result<()> {
    let stamp = Stamp::now();
    let (out, new_folder) = match args.out {
        Some(o) => (o, false),
        None if args.dirs.len() == 1 => (args.dirs[0].join("plots"), false),
        None => (output::prepare_named_dir(stamp, &["report"])?, true),
    };
    draw_plots(&args.dirs, &out, false)?;
    if new_folder {
        // A folder of its own says what it overlays; DIR/plots belongs to DIR's run.
        output::describe_dir(&out, &RunInfo::new("report", stamp, &out), None)?;
    }
    Ok(())
}
