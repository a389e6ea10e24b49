//! `asv report`: plots of run folders.

use std::path::PathBuf;

use anyhow::Result;
use asv::output;

use super::draw_plots;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Run folders (each with log.csv, metrics.json, optionally timing.json and timing.csv).
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Output folder (default: DIR/plots for one folder, runs/report-<n> for several).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Draws the plots of one run, or of several overlaid.
pub fn run(args: Args) -> Result<()> {
    let out = match args.out {
        Some(o) => o,
        None if args.dirs.len() == 1 => args.dirs[0].join("plots"),
        None => output::prepare_named_dir("report")?,
    };
    draw_plots(&args.dirs, &out, false)
}
