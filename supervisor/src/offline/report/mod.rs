//! `asv report DIR…`: the paper's figures (Figs. 5–12) of one run folder, or of several
//! overlaid, as SVG and PNG.
//!
//! A run folder holds `log.csv` (required), `metrics.json` (optional: names the run's
//! scenario and controller), `timing.json` (optional: multi-process runs; gives the
//! latency figure) and `timing.csv` (optional, read through its own reader: gives the
//! timing figure, every tick against the command deadline). Every file is checked: a missing or garbled one is an error naming the file
//! and, for `log.csv`, the line.
//!
//! Text in the PNGs is drawn with DejaVu Sans, shipped in `assets/` and compiled in, so no
//! system font or fontconfig is needed; SVGs name the `sans-serif` family and leave the font to
//! the viewer.
//!
//! Where things are: [`inputs`] reads run folders, [`figures`] says what each figure shows,
//! [`draw`] holds the drawing primitives, [`latency`] the latency and benchmark bars,
//! [`timeline`] the per-tick timing figure; this
//! file the entry points and how a figure becomes two files.

use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

mod draw;
mod figures;
mod files;
mod inputs;
mod latency;
mod study;
#[cfg(test)]
mod tests;
mod ticks;
mod timeline;

use figures::{Figure, FigureOf};
use latency::BenchFigure;

/// Why a report could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// `report` was called without a run folder.
    #[error("no run folder given")]
    NoRuns,
    /// A file could not be read (missing, unreadable, not UTF-8).
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// A line of `log.csv` is not what SPEC §7 fixes.
    #[error("{}: line {line}: {reason}", path.display())]
    Log {
        /// The file.
        path: PathBuf,
        /// 1-based line number (the header is line 1).
        line: u64,
        /// What is wrong.
        reason: String,
    },
    /// `metrics.json` or `timing.json` is not valid (serde's message names line and column).
    #[error("{}: {reason}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The run folder holds only `log.csv.partial`: its run stopped while writing the log
    /// (killed, disk full), so there is no whole log to draw.
    #[error("{}: log.csv: partial log of {ticks} ticks (the run stopped before finishing it)", dir.display())]
    Partial {
        /// The run folder.
        dir: PathBuf,
        /// Whole rows in `log.csv.partial`.
        ticks: u64,
    },
    /// The output folder or a figure could not be written.
    #[error("{}: cannot write: {reason}", path.display())]
    Write {
        /// The folder or file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The embedded font could not be loaded (a build problem, never the user's input).
    #[error("the embedded font DejaVuSans.ttf could not be loaded")]
    Font,
}

impl ReportError {
    /// Whether the user's input is at fault (exit code 2) rather than the machine (exit code 1).
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            ReportError::NoRuns
                | ReportError::Read { .. }
                | ReportError::Log { .. }
                | ReportError::Json { .. }
                | ReportError::Partial { .. }
        )
    }
}

/// How the figures are drawn (`asv report`'s options).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReportOptions {
    /// Heading (ψ, ψ_ref, e_ψ, τ_ψ's axis stays N·m) in degrees instead of radians.
    pub degrees: bool,
    /// Every figure at this size (px in the PNG, user units in the SVG) instead of its own.
    pub size: Option<(u32, u32)>,
}

/// The smallest and largest figure [`ReportOptions::size`] allows, px.
pub const SIZE_LIMITS: (u32, u32) = (320, 8000);

/// Draws the figures of the runs in `dirs` into `out` with the default options ([`report_with`]).
pub fn report(dirs: &[PathBuf], out: &Path) -> Result<Vec<PathBuf>, ReportError> {
    report_with(dirs, out, &ReportOptions::default())
}

/// Draws the figures of the runs in `dirs` into `out` (created if missing): `path`, `pose`,
/// `errors`, `commands`, `gains`, when any run has `timing.json` `latency`, and when any
/// has `timing.csv` `timing` (per tick; a folder without it gets a warning), each as
/// `.svg` and `.png`. With several runs the figures overlay them, one colour per run, labelled
/// `controller / scenario`. Returns the files written, in order.
pub fn report_with(
    dirs: &[PathBuf],
    out: &Path,
    opts: &ReportOptions,
) -> Result<Vec<PathBuf>, ReportError> {
    if dirs.is_empty() {
        return Err(ReportError::NoRuns);
    }
    let mut runs = dirs
        .iter()
        .map(|d| inputs::read_run(d))
        .collect::<Result<Vec<_>, _>>()?;
    inputs::label_runs(&mut runs, dirs);
    draw::register_font()?;
    fs::create_dir_all(out).map_err(|e| write_err(out, e))?;
    let mut written = Vec::new();
    for fig in Figure::ALL {
        if fig == Figure::Latency && runs.iter().all(|r| r.timing.is_none()) {
            continue;
        }
        if fig == Figure::Timing && runs.iter().all(|r| r.ticks.is_none()) {
            continue;
        }
        let size = opts.size.unwrap_or_else(|| fig.size());
        write_figure(
            out,
            fig.name(),
            size,
            &FigureOf {
                fig,
                runs: &runs,
                degrees: opts.degrees,
            },
            &mut written,
        )?;
    }
    Ok(written)
}

/// Draws the rows of `asv bench` (those with samples) as horizontal grouped bars, one group
/// per row, p50/p90/p99/p99.9/max on a log latency axis, into `out/bench.svg` and
/// `out/bench.png` (`out` is created if missing). Returns the files written.
pub fn bench_plot(
    report: &crate::offline::bench::BenchReport,
    out: &Path,
) -> Result<Vec<PathBuf>, ReportError> {
    draw::register_font()?;
    fs::create_dir_all(out).map_err(|e| write_err(out, e))?;
    let fig = BenchFigure::new(report);
    let mut written = Vec::new();
    write_figure(out, latency::BENCH_STEM, fig.size(), &fig, &mut written)?;
    Ok(written)
}

/// Draws the study figure (every run's RMSE per path, axis and case, each law's mean with its
/// 95 % interval, and the paired differences Fuzzy-PID − PID with theirs) into
/// `out/study.svg` and `out/study.png`. Returns the files written.
pub fn study_plot(
    rows: &[crate::offline::study::StudyRow],
    summary: &crate::offline::study::Summary,
    out: &Path,
) -> Result<Vec<PathBuf>, ReportError> {
    draw::register_font()?;
    let fig = study::StudyFigure::new(rows, summary);
    let mut written = Vec::new();
    write_figure(out, study::STUDY_STEM, fig.size(), &fig, &mut written)?;
    Ok(written)
}

/// Something drawn the same way on either backend.
trait Drawing {
    /// Draws onto `root`. `bitmap`: the backend fills a thick polyline as one polygon, so
    /// that a line crossing itself (as decimated zig-zags do) gets holes; there lines are
    /// drawn segment by segment.
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        bitmap: bool,
    ) -> DrawResult<(), DB>;
}

/// Draws `drawing` as `out/stem.svg` and `out/stem.png` and appends both to `written`.
fn write_figure(
    out: &Path,
    stem: &str,
    size: (u32, u32),
    drawing: &impl Drawing,
    written: &mut Vec<PathBuf>,
) -> Result<(), ReportError> {
    let started = std::time::Instant::now();
    let svg = out.join(format!("{stem}.svg"));
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        drawing
            .draw(&root, false)
            .and_then(|()| root.present())
            .map_err(|e| write_err(&svg, e))?;
    }
    save(&svg, text.as_bytes())?;
    written.push(svg);
    let png = out.join(format!("{stem}.png"));
    // Drawn into memory and encoded here with the `png` crate instead of
    // plotters' `image` encoder: a smaller dependency tree, and files a quarter the size.
    let mut pixels = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, size).into_drawing_area();
        drawing
            .draw(&root, true)
            .and_then(|()| root.present())
            .map_err(|e| write_err(&png, e))?;
    }
    let bytes = encode_png(size, &pixels).map_err(|e| write_err(&png, e))?;
    save(&png, &bytes)?;
    written.push(png);
    tracing::debug!(
        figure = stem,
        ms = started.elapsed().as_secs_f64() * 1e3,
        "drew SVG and PNG"
    );
    Ok(())
}

fn encode_png((w, h): (u32, u32), rgb: &[u8]) -> Result<Vec<u8>, png::EncodingError> {
    let mut bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut bytes, w, h);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_compression(png::Compression::Default);
        let mut writer = encoder.write_header()?;
        writer.write_image_data(rgb)?;
        writer.finish()?;
    }
    Ok(bytes)
}

/// Writes a figure file like every other output: atomically, 0600, never through a symlink.
fn save(path: &Path, content: &[u8]) -> Result<(), ReportError> {
    let (dir, name) = match (path.parent(), path.file_name()) {
        (Some(d), Some(n)) => (d, n.to_string_lossy().into_owned()),
        _ => return Err(write_err(path, "not a file path")),
    };
    asv_files::write_file(dir, &name, content).map_err(|e| write_err(path, e))
}

fn write_err(path: &Path, e: impl std::fmt::Display) -> ReportError {
    ReportError::Write {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}
