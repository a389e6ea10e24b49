//! The latency figures: the loop's timing percentiles per run (`latency`), and the
//! benchmark's rows (`asv bench`'s `bench` figure), both as bars on a log scale.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::draw::{
    bar_label, centred_note, draw_lines, grid, header, log_axis, overlay_width, positive_span,
    stacked, text_style, tick_label, titled_note, Entry, Line, PALETTE,
};
use super::inputs::Run;
use super::ticks::{hist_edge, HIST_BINS};
use super::timeline::FAILSAFE;
use super::Drawing;
use crate::offline::bench::{BenchReport, BenchRow};
use asv_run_folder::timing_json::{LatencyStats, Mode};

/// The percentiles a bar group shows, in order.
const PERCENTILES: [&str; 5] = ["p50", "p90", "p99", "p99.9", "max"];

/// The values of [`PERCENTILES`].
fn percentiles(l: &LatencyStats) -> [f64; 5] {
    [l.p50, l.p90, l.p99, l.p999, l.max]
}

/// The distinct command deadlines of the paced runs (lockstep waits for every command), µs.
fn deadlines(runs: &[&Run]) -> Vec<(f64, RGBColor)> {
    let mut d: Vec<(f64, RGBColor)> = runs
        .iter()
        .filter_map(|r| {
            let t = r.timing.as_ref().filter(|t| t.mode == Mode::Realtime)?;
            Some((t.command_deadline_us?, r.color))
        })
        .collect();
    d.sort_by(|a, b| a.0.total_cmp(&b.0));
    d.dedup_by(|a, b| a.0 == b.0);
    d
}

/// The titles of the two percentile panels, wake-up lateness then loop latency.
const LATENCY_TITLES: [&str; 2] = [
    "Wake-up lateness (after t₀ + k·T)",
    "Loop latency (state_k → cmd_k)",
];

/// Percentiles of wake-up lateness and loop latency as grouped bars on a log scale, the
/// command deadline across the loop latency's; and, for runs with `timing.csv`, the
/// histogram of every tick's state→cmd with the deadline.
pub(super) fn draw_latency<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    runs: &[&Run],
    bitmap: bool,
) -> DrawResult<(), DB> {
    let deadlines = deadlines(runs);
    let with_histogram = runs.iter().any(|r| r.ticks.is_some());
    let panels = if with_histogram { 3 } else { 2 };
    stacked(area, (1, panels), |m, panel, _| {
        if m == 2 {
            return draw_histogram(panel, runs, &deadlines, bitmap);
        }
        // Only the loop latency is held to the command deadline.
        let held_to: &[(f64, RGBColor)] = if m == 1 { &deadlines } else { &[] };
        draw_percentiles(panel, LATENCY_TITLES[m], &latency_stats(runs, m), held_to)
    })
}

/// Each run's statistics for percentile panel `m` (0: wake-up lateness, 1: loop latency),
/// with its mode; runs without `timing.json` are left out.
fn latency_stats<'r>(runs: &[&'r Run], m: usize) -> Vec<(&'r Run, LatencyStats, Mode)> {
    runs.iter()
        .filter_map(|r| {
            let t = r.timing.as_ref()?;
            let s = if m == 0 {
                t.wake_lateness_us
            } else {
                t.loop_latency_us
            };
            Some((*r, s, t.mode))
        })
        .collect()
}

/// A chart on one panel of the latency figure: its margins, `title` and label areas, the
/// same on all three panels.
fn panel_chart<'a, DB: DrawingBackend>(
    panel: &'a DrawingArea<DB, Shift>,
    title: &str,
) -> ChartBuilder<'a, 'static, DB> {
    let mut builder = ChartBuilder::on(panel);
    builder
        .margin(10)
        .margin_right(20)
        .caption(title, text_style(16))
        .x_label_area_size(36)
        .y_label_area_size(70);
    builder
}

/// One percentile panel: a bar group per percentile, a bar per run, and the `deadlines`
/// across (the axis reaches up to them).
fn draw_percentiles<DB: DrawingBackend>(
    panel: &DrawingArea<DB, Shift>,
    title: &str,
    stats: &[(&Run, LatencyStats, Mode)],
    deadlines: &[(f64, RGBColor)],
) -> DrawResult<(), DB> {
    let (lo, hi) = positive_span(
        stats
            .iter()
            .filter(|(_, s, _)| s.samples > 0)
            .flat_map(|(_, s, _)| percentiles(s)),
    );
    let hi = deadlines.iter().map(|d| d.0).fold(hi, f64::max);
    if !lo.is_finite() {
        let lockstep = stats.iter().all(|s| s.2 == Mode::Lockstep);
        let why = if !stats.is_empty() && lockstep {
            "no samples (lockstep runs are not paced)"
        } else {
            "no samples"
        };
        return titled_note(panel, title, why);
    }
    let floor = lo / 2.0;
    let mut chart =
        panel_chart(panel, title).build_cartesian_2d(-0.5f64..4.5f64, log_axis(floor, hi * 2.0))?;
    grid(chart.configure_mesh().disable_x_mesh(), 13, 14)
        .y_desc("latency [µs]")
        .x_labels(6)
        .x_label_formatter(&|v| {
            let k = v.round();
            if (v - k).abs() < 1e-6 && (0.0..5.0).contains(&k) {
                PERCENTILES[k as usize].to_string()
            } else {
                String::new()
            }
        })
        .y_label_formatter(&tick_label)
        .draw()?;
    draw_percentile_bars(&mut chart, stats, floor)?;
    for (d, _) in deadlines {
        chart.draw_series(DashedLineSeries::new(
            [(-0.5, *d), (4.5, *d)],
            8,
            4,
            ShapeStyle::from(FAILSAFE).stroke_width(1),
        ))?;
        chart.draw_series(std::iter::once(Text::new(
            format!("command deadline {} µs", bar_label(*d)),
            (-0.45, *d),
            text_style(12)
                .color(&FAILSAFE)
                .pos(Pos::new(HPos::Left, VPos::Bottom)),
        )))?;
    }
    Ok(())
}

/// The bars of a percentile panel, from `floor` up: run `i` is the `i`-th bar of each group,
/// labelled with its value while there are two runs at most.
fn draw_percentile_bars<DB: DrawingBackend, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    stats: &[(&Run, LatencyStats, Mode)],
    floor: f64,
) -> DrawResult<(), DB>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let n = stats.len() as f64;
    let width = 0.8 / n;
    for (i, (r, s, _)) in stats.iter().enumerate() {
        if s.samples == 0 {
            continue;
        }
        for (c, v) in percentiles(s).into_iter().enumerate() {
            if !(v > 0.0 && v.is_finite()) {
                continue;
            }
            let x0 = c as f64 - 0.4 + i as f64 * width;
            let x1 = x0 + width * 0.9;
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x0, floor), (x1, v)],
                r.color.filled(),
            )))?;
            if stats.len() <= 2 {
                chart.draw_series(std::iter::once(Text::new(
                    bar_label(v),
                    (0.5 * (x0 + x1), v),
                    text_style(12).pos(Pos::new(HPos::Center, VPos::Bottom)),
                )))?;
            }
        }
    }
    Ok(())
}

/// Where an empty bin sits on the histogram's log count axis.
const FLOOR: f64 = 0.5;

/// Every tick's state→cmd as a histogram (log-spaced bins, a step line per run so that
/// overlays stay visible), with the command deadline.
fn draw_histogram<DB: DrawingBackend>(
    panel: &DrawingArea<DB, Shift>,
    runs: &[&Run],
    deadlines: &[(f64, RGBColor)],
    bitmap: bool,
) -> DrawResult<(), DB> {
    let title = "state_k → cmd_k, every tick";
    let hists: Vec<(&Run, &[u64])> = runs
        .iter()
        .filter_map(|r| Some((*r, r.ticks.as_ref()?.hist.as_slice())))
        .filter(|(_, h)| h.iter().any(|c| *c > 0))
        .collect();
    let Some((lo, hi)) = occupied_bins(&hists) else {
        return titled_note(panel, title, "no samples");
    };
    let x_lo = hist_edge(lo.saturating_sub(1));
    let x_hi = deadlines
        .iter()
        .map(|d| d.0 * 1.5)
        .fold(hist_edge((hi + 2).min(HIST_BINS)), f64::max);
    let top = hists
        .iter()
        .flat_map(|(_, h)| h.iter())
        .copied()
        .max()
        .unwrap_or(1) as f64;
    let mut chart = panel_chart(panel, title)
        // Counts on a log scale too: the tail is a handful of ticks against thousands.
        .build_cartesian_2d(log_axis(x_lo, x_hi), log_axis(FLOOR, top * 2.0))?;
    grid(&mut chart.configure_mesh(), 13, 14)
        .x_desc("latency [µs] (log scale)")
        .y_desc("ticks per bin (log scale)")
        .x_label_formatter(&tick_label)
        .y_label_formatter(&tick_label)
        .draw()?;
    draw_lines(&mut chart, &histogram_lines(&hists, lo, hi), bitmap)?;
    for (d, _) in deadlines {
        chart.draw_series(DashedLineSeries::new(
            [(*d, FLOOR), (*d, top * 2.0)],
            8,
            4,
            ShapeStyle::from(FAILSAFE).stroke_width(1),
        ))?;
        chart.draw_series(std::iter::once(Text::new(
            " deadline",
            (*d, top * 1.8),
            text_style(12)
                .color(&FAILSAFE)
                .pos(Pos::new(HPos::Left, VPos::Top)),
        )))?;
    }
    Ok(())
}

/// The first and last bin any run's histogram has ticks in (`None`: no run has any), so the
/// axis leaves out the empty bins on either side.
fn occupied_bins(hists: &[(&Run, &[u64])]) -> Option<(usize, usize)> {
    let occupied = |h: &[u64]| {
        let first = h.iter().position(|c| *c > 0).unwrap_or(0);
        let last = h.iter().rposition(|c| *c > 0).unwrap_or(0);
        (first, last)
    };
    hists
        .iter()
        .map(|(_, h)| occupied(h))
        .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
}

/// A step line per run over bins `lo..=hi`, empty bins at [`FLOOR`] (a log axis has no 0),
/// the first run drawn widest.
fn histogram_lines(hists: &[(&Run, &[u64])], lo: usize, hi: usize) -> Vec<Line> {
    let n = hists.len();
    hists
        .iter()
        .enumerate()
        .map(|(i, (r, h))| {
            let count = |c: u64| (c as f64).max(FLOOR);
            let mut points = vec![(hist_edge(lo), FLOOR)];
            for (b, c) in h.iter().enumerate().take(hi + 1).skip(lo) {
                points.push((hist_edge(b), count(*c)));
                points.push((hist_edge(b + 1), count(*c)));
            }
            points.push((hist_edge(hi + 1), FLOOR));
            Line {
                points,
                color: r.color,
                dashed: false,
                width: overlay_width(i, n),
            }
        })
        .collect()
}

/// Stem of the benchmark figure's files.
pub(super) const BENCH_STEM: &str = "bench";
/// Longest machine description kept in the benchmark figure's title (chars).
const BENCH_TITLE_CHARS: usize = 90;
/// Height of one row group of the benchmark figure (px).
const BENCH_ROW_H: u32 = 80;

/// The benchmark figure of a report: its rows with samples, and its title.
pub(super) struct BenchFigure<'a> {
    rows: Vec<&'a BenchRow>,
    title: String,
}

impl<'a> BenchFigure<'a> {
    pub(super) fn new(report: &'a BenchReport) -> Self {
        Self {
            rows: report
                .rows
                .iter()
                .filter(|r| r.latency.samples > 0)
                .collect(),
            title: format!(
                "asv bench — {}",
                truncated(report.machine.trim(), BENCH_TITLE_CHARS)
            ),
        }
    }

    pub(super) fn size(&self) -> (u32, u32) {
        bench_size(self.rows.len())
    }
}

impl Drawing for BenchFigure<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        _bitmap: bool,
    ) -> DrawResult<(), DB> {
        draw_bench(root, &self.title, &self.rows)
    }
}

/// Size of the benchmark figure with `rows` row groups.
pub(super) fn bench_size(rows: usize) -> (u32, u32) {
    (1200, 150 + BENCH_ROW_H * rows.max(2) as u32)
}

/// `s` cut to `max` chars, the last of them `…`.
fn truncated(s: &str, max: usize) -> String {
    if s.chars().count() <= max {
        s.to_string()
    } else {
        let mut t: String = s.chars().take(max.saturating_sub(1)).collect();
        t.push('…');
        t
    }
}

/// The benchmark figure: title and legend on top, then one bar group per row, top to bottom
/// in the report's order, names left of the axis.
fn draw_bench<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    rows: &[&BenchRow],
) -> DrawResult<(), DB> {
    root.fill(&WHITE)?;
    let entries: Vec<Entry> = PERCENTILES
        .iter()
        .zip(PALETTE)
        .map(|(n, color)| Entry {
            label: (*n).to_string(),
            color,
            dashed: false,
        })
        .collect();
    let body = header(root, title, &entries)?;
    let (lo, hi) = positive_span(rows.iter().flat_map(|r| percentiles(&r.latency)));
    if !lo.is_finite() {
        return centred_note(&body, "no samples");
    }
    let label_font = text_style(13);
    let (labels, label_w) = bench_labels(&body, rows, &label_font)?;
    let n = rows.len();
    // Row i is drawn at y = n − 1 − i, so the first row is on top.
    let y_of = |i: usize| (n - 1 - i) as f64;
    let floor = lo / 2.0;
    let top = hi * 3.0;
    let mut chart = ChartBuilder::on(&body)
        .margin(10)
        .margin_right(30)
        .x_label_area_size(44)
        .y_label_area_size(label_w + 16)
        .build_cartesian_2d(log_axis(floor, top), -0.5f64..n as f64 - 0.5)?;
    grid(chart.configure_mesh().disable_y_mesh(), 13, 14)
        .x_desc("latency [µs] (log scale)")
        .x_label_formatter(&tick_label)
        .y_labels(0)
        .draw()?;
    // The names, drawn by hand: a plain f64 axis cannot be told to tick at the groups only.
    for (i, name) in labels.into_iter().enumerate() {
        let (x, y) = chart.backend_coord(&(floor, y_of(i)));
        root.draw(&Text::new(
            name,
            (x - 8, y),
            label_font.clone().pos(Pos::new(HPos::Right, VPos::Center)),
        ))?;
    }
    let height = 0.8 / PERCENTILES.len() as f64;
    for (i, r) in rows.iter().enumerate() {
        for (c, v) in percentiles(&r.latency).into_iter().enumerate() {
            if !(v > 0.0 && v.is_finite()) {
                continue;
            }
            // p50 on top of its group, max at the bottom.
            let y1 = y_of(i) + 0.4 - c as f64 * height;
            let y0 = y1 - height * 0.9;
            chart.draw_series(std::iter::once(Rectangle::new(
                [(floor, y0), (v, y1)],
                PALETTE[c].filled(),
            )))?;
            chart.draw_series(std::iter::once(Text::new(
                format!(" {}", bar_label(v)),
                (v, 0.5 * (y0 + y1)),
                text_style(11).pos(Pos::new(HPos::Left, VPos::Center)),
            )))?;
        }
    }
    Ok(())
}

/// The rows' names for left of the axis, and the width they need: as wide as the widest, at
/// most 45 % of the figure; longer names are cut with `…`.
fn bench_labels<DB: DrawingBackend>(
    body: &DrawingArea<DB, Shift>,
    rows: &[&BenchRow],
    label_font: &TextStyle,
) -> DrawResult<(Vec<String>, u32), DB> {
    let (w, _) = body.dim_in_pixel();
    let max_label = (w as f64 * 0.45) as u32;
    let mut labels = Vec::with_capacity(rows.len());
    let mut label_w = 0;
    for r in rows {
        let mut name = r.name.clone();
        let mut keep = name.chars().count();
        while keep > 4 && body.estimate_text_size(&name, label_font)?.0 > max_label {
            keep -= 1;
            name = truncated(&r.name, keep);
        }
        label_w = label_w.max(body.estimate_text_size(&name, label_font)?.0);
        labels.push(name);
    }
    Ok((labels, label_w))
}
