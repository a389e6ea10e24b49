//! `asv report`: plots of run folders.

use std::path::PathBuf;

use anyhow::Result;
use asv::output;
use asv_run_folder::run_json::Stamp;

use super::draw_plots;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Run folders (each with log.csv, metrics.json, optionally timing.json and timing.csv).
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Output folder (default: DIR/plots for one folder, runs/<UTC time>_report for several).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Heading in degrees (default: radians).
    #[arg(long)]
    degrees: bool,
    /// Every figure at WIDTHxHEIGHT pixels (320 to 8000 each), e.g. 1600x1200.
    #[arg(long, value_name = "WxH", value_parser = figure_size)]
    size: Option<(u32, u32)>,
}

/// `WxH`, each within [`asv::offline::report::SIZE_LIMITS`].
fn figure_size(text: &str) -> Result<(u32, u32), String> {
    let (lo, hi) = asv::offline::report::SIZE_LIMITS;
    let (w, h) = text
        .split_once(['x', 'X'])
        .ok_or("expected WIDTHxHEIGHT, e.g. 1600x1200")?;
    let side = |s: &str| -> Result<u32, String> {
        let v: u32 = s
            .trim()
            .parse()
            .map_err(|_| format!("`{s}` is not a whole number of pixels"))?;
        if (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(format!("{v} px is outside {lo} to {hi}"))
        }
    };
    Ok((side(w)?, side(h)?))
}

/// Draws the plots of one run, or of several overlaid.
pub fn run(args: Args) -> Result<()> {
    let stamp = Stamp::now();
    let (out, new_folder) = match args.out {
        Some(o) => {
            // Reused if it is a folder (the figures replaced), but never a file.
            output::out_folder_exists(&o)?;
            (o, false)
        }
        None if args.dirs.len() == 1 => (args.dirs[0].join("plots"), false),
        None => (
            output::prepare_named_dir(stamp, output::Latest::Tool("report"), &["report"])?,
            true,
        ),
    };
    let opts = asv::offline::report::ReportOptions {
        degrees: args.degrees,
        size: args.size,
    };
    draw_plots(&args.dirs, &out, &opts, false)?;
    if new_folder {
        // A folder of its own says what it overlays; DIR/plots belongs to DIR's run.
        output::describe_dir(&out, &asv::describe::run_info("report", stamp, &out), None)?;
    }
    Ok(())
}
