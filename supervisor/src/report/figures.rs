//! Which figures a report has and what each shows: the paper's path, pose, error, command
//! and gain figures (Figs. 5–12) and the loop's latency.

use std::ops::Range;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::draw::{
    decimate, draw_lines, header, stacked, text_style, tick_label, time_panel, value_range, Entry,
    Line, REFERENCE,
};
use super::inputs::Run;
use super::{latency, timeline, Drawing};
use crate::record::Column;

/// Largest number of points a path line gets (uniform stride beyond).
const PATH_POINTS: usize = 4000;

/// The figures, in the order they are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Figure {
    Path,
    Pose,
    Errors,
    Commands,
    Gains,
    Latency,
    Timing,
}

impl Figure {
    pub(super) const ALL: [Figure; 7] = [
        Figure::Path,
        Figure::Pose,
        Figure::Errors,
        Figure::Commands,
        Figure::Gains,
        Figure::Latency,
        Figure::Timing,
    ];

    /// File stem.
    pub(super) fn name(self) -> &'static str {
        match self {
            Figure::Path => "path",
            Figure::Pose => "pose",
            Figure::Errors => "errors",
            Figure::Commands => "commands",
            Figure::Gains => "gains",
            Figure::Latency => "latency",
            Figure::Timing => "timing",
        }
    }

    /// Size in pixels (PNG) or user units (SVG).
    pub(super) fn size(self) -> (u32, u32) {
        match self {
            Figure::Path => (900, 860),
            Figure::Pose | Figure::Errors | Figure::Commands => (1000, 900),
            Figure::Gains => (1200, 900),
            Figure::Latency => (1000, 480),
            Figure::Timing => (1200, 800),
        }
    }

    fn title(self) -> &'static str {
        match self {
            Figure::Path => "Path in the horizontal plane",
            Figure::Pose => "Pose and reference",
            Figure::Errors => "Tracking errors",
            Figure::Commands => "Control commands",
            Figure::Gains => "Controller gains",
            Figure::Latency => "Loop timing (percentiles)",
            Figure::Timing => "Loop timing per tick",
        }
    }
}

/// Figure `fig` of `runs`, ready to draw.
pub(super) struct FigureOf<'a> {
    pub fig: Figure,
    pub runs: &'a [Run],
}

impl Drawing for FigureOf<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        bitmap: bool,
    ) -> DrawResult<(), DB> {
        let (fig, runs) = (self.fig, self.runs);
        root.fill(&WHITE)?;
        let mut scenarios: Vec<&str> = Vec::new();
        for r in runs {
            if !scenarios.contains(&r.scenario.as_str()) {
                scenarios.push(&r.scenario);
            }
        }
        let title = format!("{} — {}", fig.title(), scenarios.join(", "));
        let with_reference = matches!(fig, Figure::Path | Figure::Pose);
        let mut entries = Vec::new();
        let shown: Vec<&Run> = match fig {
            Figure::Latency => runs.iter().filter(|r| r.timing.is_some()).collect(),
            Figure::Timing => runs.iter().filter(|r| r.ticks.is_some()).collect(),
            _ => runs.iter().collect(),
        };
        if with_reference {
            entries.push(Entry {
                label: "reference".into(),
                color: REFERENCE,
                dashed: true,
            });
        }
        for (i, r) in shown.iter().enumerate() {
            entries.push(Entry {
                label: r.label.clone(),
                color: r.color,
                dashed: false,
            });
            if with_reference && own_reference(runs, i) {
                entries.push(Entry {
                    label: format!("reference of {}", r.label),
                    color: r.color,
                    dashed: true,
                });
            }
        }
        if fig == Figure::Timing {
            entries.extend(timeline::legend());
        }
        let body = header(root, &title, &entries)?;
        let three = |cols: [Column; 3], descs: [&str; 3], captions: [&str; 3]| -> Vec<Series> {
            (0..3)
                .map(|a| Series {
                    column: cols[a],
                    caption: captions[a].to_string(),
                    desc: descs[a].to_string(),
                })
                .collect()
        };
        let (grid, series, references) = match fig {
            Figure::Path => return draw_path(&body, runs, bitmap),
            Figure::Latency => return latency::draw_latency(&body, &shown),
            Figure::Timing => return timeline::draw_timeline(&body, &shown, bitmap),
            // Fig. 6/10: x, y, ψ and their references against time.
            Figure::Pose => (
                (3, 1),
                three(
                    Column::ETA,
                    ["x [m]", "y [m]", "ψ [rad]"],
                    ["North position x", "East position y", "Heading ψ"],
                ),
                Some(Column::ETA_REF),
            ),
            // Figs. 7/11.
            Figure::Errors => (
                (3, 1),
                three(
                    Column::ERROR,
                    ["e_x [m]", "e_y [m]", "e_ψ [rad]"],
                    ["North error e_x", "East error e_y", "Heading error e_ψ"],
                ),
                None,
            ),
            // Figs. 8/12.
            Figure::Commands => (
                (3, 1),
                three(
                    Column::TAU,
                    ["τ_x [N]", "τ_y [N]", "τ_ψ [N·m]"],
                    ["Surge force τ_x", "Sway force τ_y", "Yaw moment τ_ψ"],
                ),
                None,
            ),
            Figure::Gains => ((3, 3), gains(), None),
        };
        draw_time_series(&body, runs, grid, &series, references, bitmap)
    }
}

/// One panel against time: the column it draws, its caption and y-axis description.
struct Series {
    column: Column,
    caption: String,
    desc: String,
}

/// The nine gains: rows x, y, ψ; columns Kp, Ki, Kd.
fn gains() -> Vec<Series> {
    let axes = ["x", "y", "ψ"];
    let units = [
        ["N/m", "N/(m·s)", "N·s/m"],
        ["N/m", "N/(m·s)", "N·s/m"],
        ["N·m/rad", "N·m/(rad·s)", "N·m·s/rad"],
    ];
    let names = ["Kp", "Ki", "Kd"];
    Column::GAINS
        .into_iter()
        .enumerate()
        .map(|(p, column)| {
            let (a, g) = (p / 3, p % 3);
            Series {
                column,
                caption: format!("{} ({})", names[g], axes[a]),
                desc: format!("[{}]", units[a][g]),
            }
        })
        .collect()
}

/// Stacked time panels, one per series, each overlaying the runs; with `references` (one
/// column per series) each panel also shows the reference of run 0 and every run whose
/// reference differs, dashed and on top, so that a vessel on its path does not hide them.
/// Grids wider than one column use the smaller type.
fn draw_time_series<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    runs: &[Run],
    grid: (usize, usize),
    series: &[Series],
    references: Option<[Column; 3]>,
    bitmap: bool,
) -> DrawResult<(), DB> {
    let t = time_range(runs);
    stacked(area, grid, |p, panel, bottom| {
        let s = &series[p];
        let mut lines: Vec<Line> = runs
            .iter()
            .map(|r| Line {
                points: decimate(r.col(Column::T), r.col(s.column)),
                color: r.color,
                dashed: false,
            })
            .collect();
        if let Some(reference) = references.map(|cols| cols[p]) {
            for (i, r) in runs.iter().enumerate() {
                if i == 0 || own_reference(runs, i) {
                    lines.push(Line {
                        points: decimate(r.col(Column::T), r.col(reference)),
                        color: if i == 0 { REFERENCE } else { r.color },
                        dashed: true,
                    });
                }
            }
        }
        time_panel(
            panel,
            &s.caption,
            &s.desc,
            t.clone(),
            &lines,
            bottom,
            grid.1 > 1,
            bitmap,
        )
    })
}

fn time_range(runs: &[Run]) -> Range<f64> {
    let start = runs
        .iter()
        .map(|r| r.col(Column::T)[0])
        .fold(f64::INFINITY, f64::min);
    // One tick past the last row: the time the run covers (`ticks·dt`).
    let end = runs
        .iter()
        .map(|r| {
            let t = r.col(Column::T);
            let dt = if t.len() > 1 { t[1] - t[0] } else { 0.0 };
            r.t_end() + dt
        })
        .fold(f64::NEG_INFINITY, f64::max);
    if end > start {
        start..end
    } else {
        start..start + 1.0
    }
}

/// Whether run `i`'s reference needs its own line (it differs from run 0's).
fn own_reference(runs: &[Run], i: usize) -> bool {
    i > 0 && !runs[i].same_reference(&runs[0])
}

/// Fig. 5/9: y (east) horizontal, x (north) vertical, equal aspect.
fn draw_path<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    runs: &[Run],
    bitmap: bool,
) -> DrawResult<(), DB> {
    let mut lines = Vec::new();
    let path = |r: &Run, x: Column, y: Column, color, dashed| {
        let n = r.col(x).len();
        let stride = n.div_ceil(PATH_POINTS).max(1);
        let mut points: Vec<(f64, f64)> = (0..n)
            .step_by(stride)
            .map(|k| (r.col(y)[k], r.col(x)[k]))
            .collect();
        if !(n - 1).is_multiple_of(stride) {
            points.push((r.col(y)[n - 1], r.col(x)[n - 1]));
        }
        Line {
            points,
            color,
            dashed,
        }
    };
    for (i, r) in runs.iter().enumerate() {
        if i == 0 || own_reference(runs, i) {
            let color = if i == 0 { REFERENCE } else { r.color };
            lines.push(path(r, Column::XRef, Column::YRef, color, true));
        }
    }
    for r in runs {
        lines.push(path(r, Column::X, Column::Y, r.color, false));
    }
    // References on top, as in the pose figure.
    let refs = lines.len() - runs.len();
    lines.rotate_left(refs);
    let east = value_range(&lines, true);
    let north = value_range(&lines, false);
    let (margin, x_area, y_area) = (15u32, 50u32, 70u32);
    let (w, h) = area.dim_in_pixel();
    let pw = w.saturating_sub(2 * margin + y_area).max(1) as f64;
    let ph = h.saturating_sub(2 * margin + x_area).max(1) as f64;
    // Metres per pixel: the larger of the two; widen the other range to match.
    let scale = ((east.end - east.start) / pw).max((north.end - north.start) / ph);
    let widen = |r: Range<f64>, px: f64| {
        let c = 0.5 * (r.start + r.end);
        (c - 0.5 * scale * px)..(c + 0.5 * scale * px)
    };
    let (east, north) = (widen(east, pw), widen(north, ph));
    let mut chart = ChartBuilder::on(area)
        .margin(margin)
        .x_label_area_size(x_area)
        .y_label_area_size(y_area)
        .build_cartesian_2d(east, north)?;
    chart
        .configure_mesh()
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(205, 205, 205))
        .label_style(text_style(13))
        .axis_desc_style(text_style(15))
        .x_desc("y (east) [m]")
        .y_desc("x (north) [m]")
        .x_label_formatter(&tick_label)
        .y_label_formatter(&tick_label)
        .draw()?;
    draw_lines(&mut chart, &lines, bitmap)?;
    // Mark the start of each run.
    for r in runs {
        let p = (r.col(Column::Y)[0], r.col(Column::X)[0]);
        chart.draw_series(std::iter::once(Circle::new(p, 5, r.color.filled())))?;
    }
    Ok(())
}
