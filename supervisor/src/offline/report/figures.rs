//! Which figures a report has and what each shows: the paper's path, pose, error, command
//! and gain figures (Figs. 5–12) and the loop's latency.

use std::ops::Range;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::draw::{
    decimate, draw_lines, grid, header, overlay_width, stacked, tick_label, time_panel,
    value_range, Entry, Limit, Line, Panel, LIMIT, REFERENCE,
};
use super::inputs::{marks, Run};
use super::{latency, timeline, Drawing};
use asv_run_folder::record::Column;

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
            Figure::Latency => (1500, 520),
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
    /// Heading in degrees.
    pub degrees: bool,
}

impl Drawing for FigureOf<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        bitmap: bool,
    ) -> DrawResult<(), DB> {
        let (fig, runs) = (self.fig, self.runs);
        root.fill(&WHITE)?;
        let title = self.title();
        let shown: Vec<&Run> = match fig {
            Figure::Latency => runs.iter().filter(|r| r.timing.is_some()).collect(),
            Figure::Timing => runs.iter().filter(|r| r.ticks.is_some()).collect(),
            _ => runs.iter().collect(),
        };
        let body = header(root, &title, &self.entries(&shown))?;
        let (heading, _) = self.heading();
        let psi = format!("ψ [{heading}]");
        let e_psi = format!("e_ψ [{heading}]");
        let (grid, series, references) = match fig {
            Figure::Path => return draw_path(&body, runs, bitmap),
            Figure::Latency => return latency::draw_latency(&body, &shown, bitmap),
            Figure::Timing => return timeline::draw_timeline(&body, &shown, bitmap),
            // Fig. 6/10: x, y, ψ and their references against time.
            Figure::Pose => (
                (3, 1),
                self.three(
                    Column::ETA,
                    ["x [m]", "y [m]", &psi],
                    ["North position x", "East position y", "Heading ψ"],
                ),
                Some(Column::ETA_REF),
            ),
            // Figs. 7/11.
            Figure::Errors => (
                (3, 1),
                self.three(
                    Column::ERROR,
                    ["e_x [m]", "e_y [m]", &e_psi],
                    ["North error e_x", "East error e_y", "Heading error e_ψ"],
                ),
                None,
            ),
            // Figs. 8/12.
            Figure::Commands => (
                (3, 1),
                self.three(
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

impl FigureOf<'_> {
    /// The figure's title and the scenarios of its runs, each named once.
    fn title(&self) -> String {
        let mut scenarios: Vec<&str> = Vec::new();
        for r in self.runs {
            if !scenarios.contains(&r.scenario.as_str()) {
                scenarios.push(&r.scenario);
            }
        }
        format!("{} — {}", self.fig.title(), scenarios.join(", "))
    }

    /// The legend: the reference (path and pose), each `shown` run and the references of
    /// its own, and the timeline's colours.
    fn entries(&self, shown: &[&Run]) -> Vec<Entry> {
        let (fig, runs) = (self.fig, self.runs);
        let with_reference = matches!(fig, Figure::Path | Figure::Pose);
        let mut entries = Vec::new();
        if with_reference {
            entries.push(Entry {
                label: "reference".into(),
                color: REFERENCE,
                dashed: true,
            });
        }
        for (i, r) in shown.iter().enumerate() {
            entries.push(Entry {
                label: legend_label(fig, r, self.degrees),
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
        entries
    }

    /// The heading's unit and the factor from radians to it.
    fn heading(&self) -> (&'static str, f64) {
        match self.degrees {
            true => ("deg", 180.0 / std::f64::consts::PI),
            false => ("rad", 1.0),
        }
    }

    /// Three panels, one per axis of `cols`: ψ's in the heading's unit (τ_ψ stays in N·m),
    /// and the actuator limits on the command figure.
    fn three(&self, cols: [Column; 3], descs: [&str; 3], captions: [&str; 3]) -> Vec<Series> {
        let fig = self.fig;
        let (_, heading_scale) = self.heading();
        (0..3)
            .map(|a| Series {
                column: cols[a],
                caption: captions[a].to_string(),
                desc: descs[a].to_string(),
                // ψ, ψ_ref and e_ψ; τ_ψ stays in N·m.
                scale: if a == 2 && fig != Figure::Commands {
                    heading_scale
                } else {
                    1.0
                },
                limit: (fig == Figure::Commands).then_some(a),
            })
            .collect()
    }
}

/// One panel against time: the column it draws, its caption and y-axis description.
struct Series {
    column: Column,
    caption: String,
    desc: String,
    /// Values are drawn times this (radians to degrees, or 1).
    scale: f64,
    /// The axis whose actuator limit `±τ_max` the panel shows.
    limit: Option<usize>,
}

/// A run's legend entry: its label, with the RMSE where the figure is about the error (the
/// planar position's on the path, each axis' on the errors).
fn legend_label(fig: Figure, r: &Run, degrees: bool) -> String {
    let Some([x, y, psi, position]) = r.rmse else {
        return r.label.clone();
    };
    let (psi, unit) = match degrees {
        true => (psi.to_degrees(), "deg"),
        false => (psi, "rad"),
    };
    match fig {
        Figure::Path => format!("{} — RMSE {position:.3} m", r.label),
        Figure::Errors => format!(
            "{} — RMSE x {x:.3} m, y {y:.3} m, ψ {psi:.3} {unit}",
            r.label
        ),
        _ => r.label.clone(),
    }
}

/// `±τ_max` of `axis`, of every distinct limit among the runs.
fn limits(runs: &[Run], axis: usize) -> Vec<Limit> {
    let unit = ["N", "N", "N·m"][axis];
    let mut values: Vec<f64> = runs.iter().filter_map(|r| Some(r.tau_max?[axis])).collect();
    values.sort_by(f64::total_cmp);
    values.dedup();
    values
        .into_iter()
        .flat_map(|v| {
            [
                Limit {
                    y: v,
                    label: format!("τ_max {} {unit}", tick_label(&v)),
                },
                Limit {
                    y: -v,
                    label: format!("−τ_max {} {unit}", tick_label(&v)),
                },
            ]
        })
        .collect()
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
                scale: 1.0,
                limit: None,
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
    let marks = marks(runs);
    let scaled = |r: &Run, c: Column, scale: f64| {
        let mut points = decimate(r.col(Column::T), r.col(c));
        if scale != 1.0 {
            points.iter_mut().for_each(|p| p.1 *= scale);
        }
        points
    };
    stacked(area, grid, |p, panel, bottom| {
        let s = &series[p];
        let mut lines: Vec<Line> = runs
            .iter()
            .enumerate()
            .map(|(i, r)| Line {
                points: scaled(r, s.column, s.scale),
                color: r.color,
                dashed: false,
                width: overlay_width(i, runs.len()),
            })
            .collect();
        if let Some(reference) = references.map(|cols| cols[p]) {
            for (i, r) in runs.iter().enumerate() {
                if i == 0 || own_reference(runs, i) {
                    lines.push(Line {
                        points: scaled(r, reference, s.scale),
                        color: if i == 0 { REFERENCE } else { r.color },
                        dashed: true,
                        // Over the runs and wide enough to be seen on them.
                        width: 2,
                    });
                }
            }
        }
        let limits = s.limit.map(|a| limits(runs, a)).unwrap_or_default();
        let spec = Panel {
            caption: &s.caption,
            y_desc: &s.desc,
            t: t.clone(),
            lines: &lines,
            marks: &marks,
            limits: &limits,
            x_desc: bottom,
            small: grid.1 > 1,
        };
        time_panel(panel, &spec, bitmap)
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
        .map(|r| r.t_end() + r.dt())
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

/// The path figure's margin, x-label and y-label areas, px.
const PATH_MARGIN: u32 = 15;
const PATH_X_AREA: u32 = 50;
const PATH_Y_AREA: u32 = 70;

/// Fig. 5/9: y (east) horizontal, x (north) vertical, equal aspect.
fn draw_path<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    runs: &[Run],
    bitmap: bool,
) -> DrawResult<(), DB> {
    let lines = path_lines(runs);
    let (east, north) = equal_aspect(
        area.dim_in_pixel(),
        value_range(&lines, true),
        value_range(&lines, false),
    );
    let glyph = 0.035 * (east.end - east.start).max(north.end - north.start);
    let mut chart = ChartBuilder::on(area)
        .margin(PATH_MARGIN)
        .x_label_area_size(PATH_X_AREA)
        .y_label_area_size(PATH_Y_AREA)
        .build_cartesian_2d(east, north)?;
    grid(&mut chart.configure_mesh(), 13, 15)
        .x_desc("y (east) [m]")
        .y_desc("x (north) [m]")
        .x_label_formatter(&tick_label)
        .y_label_formatter(&tick_label)
        .draw()?;
    draw_lines(&mut chart, &lines, bitmap)?;
    for r in runs {
        draw_path_marks(&mut chart, r, glyph)?;
    }
    Ok(())
}

/// Run `r`'s track of columns `x` (north) and `y` (east) as (east, north) points, at most
/// [`PATH_POINTS`] of them and always the last.
fn track(r: &Run, x: Column, y: Column) -> Vec<(f64, f64)> {
    let n = r.col(x).len();
    let stride = n.div_ceil(PATH_POINTS).max(1);
    let mut points: Vec<(f64, f64)> = (0..n)
        .step_by(stride)
        .map(|k| (r.col(y)[k], r.col(x)[k]))
        .collect();
    if !(n - 1).is_multiple_of(stride) {
        points.push((r.col(y)[n - 1], r.col(x)[n - 1]));
    }
    points
}

/// The path figure's lines: every run's track, then the reference of run 0 and of every run
/// whose reference differs, dashed (drawn last: on top, as in the pose figure).
fn path_lines(runs: &[Run]) -> Vec<Line> {
    let mut lines = Vec::new();
    for (i, r) in runs.iter().enumerate() {
        if i == 0 || own_reference(runs, i) {
            lines.push(Line {
                points: track(r, Column::XRef, Column::YRef),
                color: if i == 0 { REFERENCE } else { r.color },
                dashed: true,
                width: 2,
            });
        }
    }
    for (i, r) in runs.iter().enumerate() {
        lines.push(Line {
            points: track(r, Column::X, Column::Y),
            color: r.color,
            dashed: false,
            width: overlay_width(i, runs.len()),
        });
    }
    // References on top, as in the pose figure.
    let refs = lines.len() - runs.len();
    lines.rotate_left(refs);
    lines
}

/// The east and north ranges widened so that a metre is as long on both axes of a plot
/// area of `(w, h)` px (less the margin and label areas).
fn equal_aspect(
    (w, h): (u32, u32),
    east: Range<f64>,
    north: Range<f64>,
) -> (Range<f64>, Range<f64>) {
    let pw = w.saturating_sub(2 * PATH_MARGIN + PATH_Y_AREA).max(1) as f64;
    let ph = h.saturating_sub(2 * PATH_MARGIN + PATH_X_AREA).max(1) as f64;
    // Metres per pixel: the larger of the two; widen the other range to match.
    let scale = ((east.end - east.start) / pw).max((north.end - north.start) / ph);
    let widen = |r: Range<f64>, px: f64| {
        let c = 0.5 * (r.start + r.end);
        (c - 0.5 * scale * px)..(c + 0.5 * scale * px)
    };
    (widen(east, pw), widen(north, ph))
}

/// The start (a circle) and the end (a square) of run `r`, each with a glyph of size
/// `glyph` pointing along the heading there; swaps and restarts as diamonds on the track.
fn draw_path_marks<DB: DrawingBackend, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    r: &Run,
    glyph: f64,
) -> DrawResult<(), DB>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let last = r.col(Column::X).len() - 1;
    let at = |k: usize| {
        (
            (r.col(Column::Y)[k], r.col(Column::X)[k]),
            r.col(Column::Psi)[k],
        )
    };
    let ((start, psi0), (end, psi1)) = (at(0), at(last));
    chart.draw_series(std::iter::once(Circle::new(start, 5, r.color.filled())))?;
    chart.draw_series(std::iter::once(Rectangle::new(
        [
            (end.0 - 0.25 * glyph, end.1 - 0.25 * glyph),
            (end.0 + 0.25 * glyph, end.1 + 0.25 * glyph),
        ],
        r.color.filled(),
    )))?;
    for (p, psi) in [(start, psi0), (end, psi1)] {
        chart.draw_series(std::iter::once(Polygon::new(
            heading_glyph(p, psi, glyph),
            r.color.mix(0.85).filled(),
        )))?;
    }
    for e in &r.events {
        let k = r
            .col(Column::Tick)
            .partition_point(|t| *t < e.tick as f64)
            .min(last);
        let (p, _) = at(k);
        let d = 0.3 * glyph;
        let color = if e.restart { LIMIT } else { r.color };
        chart.draw_series(std::iter::once(Polygon::new(
            vec![
                (p.0, p.1 + d),
                (p.0 + d, p.1),
                (p.0, p.1 - d),
                (p.0 - d, p.1),
            ],
            color.filled(),
        )))?;
    }
    Ok(())
}

/// A triangle of length `len` at `p` (east, north) pointing along heading `psi` (from
/// north, clockwise: east is `sin ψ`, north `cos ψ`).
fn heading_glyph(p: (f64, f64), psi: f64, len: f64) -> Vec<(f64, f64)> {
    let (d_e, d_n) = (psi.sin(), psi.cos());
    let (n_e, n_n) = (d_n, -d_e);
    let tip = (p.0 + len * d_e, p.1 + len * d_n);
    let back = (p.0 - 0.3 * len * d_e, p.1 - 0.3 * len * d_n);
    let w = 0.35 * len;
    vec![
        tip,
        (back.0 + w * n_e, back.1 + w * n_n),
        (back.0 - w * n_e, back.1 - w * n_n),
    ]
}
