//! The timing figure: every tick's wake-up lateness and state→cmd latency (`timing.csv`)
//! against time t = k·dt, on a log scale, with the command deadline as a line, the swaps and
//! restarts as on every time panel, and the ticks the plant did not apply a command at marked
//! along the bottom.
//!
//! A run is read into buckets of consecutive ticks (their minimum and maximum, and whether a
//! failsafe fell in them), so a run of any length draws from bounded memory and a single late
//! tick still shows; it is drawn from [`DRAWN_BUCKETS`] of them, a light band from each
//! bucket's minimum to its maximum under a line through the maxima, so that the panel reads.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::draw::{
    draw_lines, draw_marks, grid, log_axis, positive_span, stacked, text_style, tick_label,
    titled_note, Entry, Frame, Line, Mark,
};
use super::inputs::{marks, Run};
use super::ticks::{Envelope, TickSeries};
use asv_run_folder::timing_json::Mode;

/// The deadline line and the marks of deadline misses and rejected commands.
pub(super) const FAILSAFE: RGBColor = RGBColor(200, 0, 0);
/// The marks of skipped ticks.
const SKIPPED: RGBColor = RGBColor(0, 0, 0);

/// The legend entries the figure adds to its runs'.
pub(super) fn legend() -> [Entry; 3] {
    let entry = |label: &str, color, dashed| Entry {
        label: label.into(),
        color,
        dashed,
    };
    [
        entry("command deadline (realtime)", FAILSAFE, true),
        entry("deadline miss / rejected command", FAILSAFE, false),
        entry("skipped tick", SKIPPED, false),
    ]
}

/// Buckets a run's envelope is drawn from: a few pixels each, where the 1200 it is read into
/// drew a zigzag from minimum to maximum that filled the panel solid.
pub(super) const DRAWN_BUCKETS: usize = 300;

/// The titles of the two panels.
const TITLES: [&str; 2] = [
    "Wake-up lateness per tick (after t₀ + k·T)",
    "Loop latency per tick (state_k → cmd_k)",
];

/// What both panels draw from: every run with `timing.csv`, its series and tick period, the
/// time they span (s), the command deadlines of the paced ones (µs) and their swaps and
/// restarts.
struct Timeline<'a> {
    series: Vec<(&'a Run, &'a TickSeries, f64)>,
    end: f64,
    deadlines: Vec<f64>,
    marks: Vec<Mark>,
}

/// The two panels: wake-up lateness, then state→cmd, of every run with `timing.csv`.
pub(super) fn draw_timeline<'a, DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    runs: &[&'a Run],
    bitmap: bool,
) -> DrawResult<(), DB> {
    let series: Vec<(&Run, &'a TickSeries, f64)> = runs
        .iter()
        .filter_map(|r| Some((*r, r.ticks.as_ref()?, r.dt())))
        .collect();
    let end = series
        .iter()
        .map(|(_, s, dt)| s.end as f64 * dt)
        .fold(0.0, f64::max);
    let end = if end > 0.0 { end } else { 1.0 };
    // The deadline applies to paced runs only: lockstep waits for every command.
    let deadlines: Vec<f64> = series
        .iter()
        .filter_map(|(r, _, _)| {
            let t = r.timing.as_ref().filter(|t| t.mode == Mode::Realtime)?;
            t.command_deadline_us
        })
        .collect();
    let timeline = Timeline {
        marks: marks(series.iter().map(|(r, _, _)| *r)),
        series,
        end,
        deadlines,
    };
    stacked(area, (2, 1), |m, panel, bottom| {
        timeline.draw_panel(panel, m, bottom, bitmap)
    })
}

/// Panel `m`'s envelope of a run: 0 the wake-up lateness, 1 the state→cmd latency.
fn envelope(s: &TickSeries, m: usize) -> &Envelope {
    if m == 0 {
        &s.wake
    } else {
        &s.latency
    }
}

impl Timeline<'_> {
    /// Panel `m` (see [`envelope`]): each run's envelope against time, the deadlines, the
    /// swaps and restarts, and the failsafe and skipped ticks along the bottom.
    fn draw_panel<DB: DrawingBackend>(
        &self,
        panel: &DrawingArea<DB, Shift>,
        m: usize,
        bottom: bool,
        bitmap: bool,
    ) -> DrawResult<(), DB> {
        let (lo, hi) = positive_span(
            self.series
                .iter()
                .flat_map(|(_, s, _)| envelope(s, m).values()),
        );
        if !lo.is_finite() {
            return titled_note(panel, TITLES[m], "no samples (lockstep runs are not paced)");
        }
        let hi = self.deadlines.iter().copied().fold(hi, f64::max);
        let (floor, top) = (lo / 2.0, hi * 2.0);
        let mut chart = ChartBuilder::on(panel)
            .margin(8)
            .margin_right(20)
            .caption(TITLES[m], text_style(16))
            .x_label_area_size(if bottom { 42 } else { 26 })
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..self.end, log_axis(floor, top))?;
        let mut mesh = chart.configure_mesh();
        grid(&mut mesh, 13, 14)
            .y_desc("latency [µs] (log scale)")
            .x_label_formatter(&tick_label)
            .y_label_formatter(&tick_label);
        if bottom {
            mesh.x_desc("t [s]");
        }
        mesh.draw()?;
        for (r, s, dt) in &self.series {
            let Band { upper, lower } = band(envelope(s, m), *dt, floor);
            let outline = upper.into_iter().chain(lower.into_iter().rev());
            chart.draw_series(std::iter::once(Polygon::new(
                outline.collect::<Vec<_>>(),
                r.color.mix(0.25).filled(),
            )))?;
        }
        draw_lines(&mut chart, &self.lines(m, floor), bitmap)?;
        // Marks rise from the floor a fifth of a decade.
        let mark_top = floor * 10f64.powf(0.2);
        for (_, s, dt) in &self.series {
            for (ticks, color) in [(&s.failsafe, FAILSAFE), (&s.skipped, SKIPPED)] {
                chart.draw_series(ticks.iter().map(|k| {
                    let x = *k as f64 * dt;
                    PathElement::new(vec![(x, floor), (x, mark_top)], color.stroke_width(2))
                }))?;
            }
        }
        let frame = Frame {
            t: 0.0..self.end,
            y: floor..top,
            lab: 13,
        };
        draw_marks(&mut chart, &self.marks, &frame)
    }

    /// Panel `m`'s lines: each run's bucket maxima, then the deadlines dashed across.
    fn lines(&self, m: usize, floor: f64) -> Vec<Line> {
        let mut lines: Vec<Line> = self
            .series
            .iter()
            .map(|(r, s, dt)| Line {
                points: band(envelope(s, m), *dt, floor).upper,
                color: r.color,
                dashed: false,
                width: 1,
            })
            .collect();
        lines.extend(self.deadlines.iter().map(|d| Line {
            points: vec![(0.0, *d), (self.end, *d)],
            color: FAILSAFE,
            dashed: true,
            width: 1,
        }));
        lines
    }
}

/// What an envelope is drawn as, against t = k·dt: a line through its maxima over a band
/// down to its minima.
struct Band {
    upper: Vec<(f64, f64)>,
    lower: Vec<(f64, f64)>,
}

/// The band of `envelope` over [`DRAWN_BUCKETS`] buckets, a 0 µs value on the axis' `floor`.
fn band(envelope: &Envelope, dt: f64, floor: f64) -> Band {
    let at = |(k, v): (u64, f64)| (k as f64 * dt, v.max(floor));
    let (upper, lower) = envelope
        .coarsened(DRAWN_BUCKETS)
        .extremes()
        .map(|(lo, hi)| (at(hi), at(lo)))
        .unzip();
    Band { upper, lower }
}
