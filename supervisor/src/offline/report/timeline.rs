//! The timing figure: every tick's wake-up lateness and state→cmd latency (`timing.csv`)
//! against the tick, on a log scale, with the command deadline as a line and the ticks the
//! plant did not apply a command at marked along the bottom.
//!
//! A run is read into buckets of consecutive ticks (their minimum and maximum, and whether a
//! failsafe fell in them), so a run of any length draws from bounded memory and a single late
//! tick still shows.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::draw::Entry;
use super::draw::{
    draw_lines, grid, log_axis, positive_span, stacked, text_style, tick_label, titled_note, Line,
};
use super::inputs::Run;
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

/// The titles of the two panels.
const TITLES: [&str; 2] = [
    "Wake-up lateness per tick (after t₀ + k·T)",
    "Loop latency per tick (state_k → cmd_k)",
];

/// What both panels draw from: every run with `timing.csv` and its series, the ticks they
/// span and the command deadlines of the paced ones, µs.
struct Timeline<'a> {
    series: Vec<(&'a Run, &'a TickSeries)>,
    end: f64,
    deadlines: Vec<f64>,
}

/// The two panels: wake-up lateness, then state→cmd, of every run with `timing.csv`.
pub(super) fn draw_timeline<'a, DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    runs: &[&'a Run],
    bitmap: bool,
) -> DrawResult<(), DB> {
    let series: Vec<(&Run, &'a TickSeries)> = runs
        .iter()
        .filter_map(|r| Some((*r, r.ticks.as_ref()?)))
        .collect();
    let end = series.iter().map(|(_, s)| s.end).max().unwrap_or(1).max(1) as f64;
    // The deadline applies to paced runs only: lockstep waits for every command.
    let deadlines: Vec<f64> = series
        .iter()
        .filter_map(|(r, _)| {
            let t = r.timing.as_ref().filter(|t| t.mode == Mode::Realtime)?;
            t.command_deadline_us
        })
        .collect();
    let timeline = Timeline {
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
    /// Panel `m` (see [`envelope`]): each run's envelope against the tick, the deadlines and
    /// the failsafe and skipped ticks along the bottom.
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
                .flat_map(|(_, s)| envelope(s, m).values()),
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
            mesh.x_desc("tick");
        }
        mesh.draw()?;
        draw_lines(&mut chart, &self.lines(m, floor), bitmap)?;
        // Marks rise from the floor a fifth of a decade.
        let mark_top = floor * 10f64.powf(0.2);
        for (_, s) in &self.series {
            for (ticks, color) in [(&s.failsafe, FAILSAFE), (&s.skipped, SKIPPED)] {
                chart.draw_series(ticks.iter().map(|k| {
                    let x = *k as f64;
                    PathElement::new(vec![(x, floor), (x, mark_top)], color.stroke_width(2))
                }))?;
            }
        }
        Ok(())
    }

    /// Panel `m`'s lines: each run's envelope (a 0 µs value on the axis' `floor`), then the
    /// deadlines dashed across.
    fn lines(&self, m: usize, floor: f64) -> Vec<Line> {
        let mut lines: Vec<Line> = self
            .series
            .iter()
            .map(|(r, s)| Line {
                // A 0 µs value sits on the axis' floor.
                points: envelope(s, m)
                    .points()
                    .into_iter()
                    .map(|(x, y)| (x, y.max(floor)))
                    .collect(),
                color: r.color,
                dashed: false,
                width: 2,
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
