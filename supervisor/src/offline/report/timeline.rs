//! The timing figure: every tick's wake-up lateness and state→cmd latency (`timing.csv`)
//! against the tick, on a log scale, with the command deadline as a line and the ticks the
//! plant did not apply a command at marked along the bottom.
//!
//! A run is read into buckets of consecutive ticks (their minimum and maximum, and whether a
//! failsafe fell in them), so a run of any length draws from bounded memory and a single late
//! tick still shows.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::draw::Entry;
use super::draw::{centred_note, draw_lines, log_axis, stacked, text_style, tick_label, Line};
use super::inputs::Run;
use super::ticks::TickSeries;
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

/// The two panels: wake-up lateness, then state→cmd, of every run with `timing.csv`.
pub(super) fn draw_timeline<'a, DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    runs: &[&'a Run],
    bitmap: bool,
) -> DrawResult<(), DB> {
    let titles = [
        "Wake-up lateness per tick (after t₀ + k·T)",
        "Loop latency per tick (state_k → cmd_k)",
    ];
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
    stacked(area, (2, 1), |m, panel, bottom| {
        let envelope = |s: &'a TickSeries| if m == 0 { &s.wake } else { &s.latency };
        let (lo, hi) = series
            .iter()
            .flat_map(|(_, s)| envelope(s).values())
            .filter(|v| *v > 0.0 && v.is_finite())
            .fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            });
        if !lo.is_finite() {
            panel.draw(&Text::new(
                titles[m],
                (panel.dim_in_pixel().0 as i32 / 2, 12),
                text_style(16).pos(Pos::new(HPos::Center, VPos::Top)),
            ))?;
            return centred_note(panel, "no samples (lockstep runs are not paced)");
        }
        let hi = deadlines.iter().copied().fold(hi, f64::max);
        let (floor, top) = (lo / 2.0, hi * 2.0);
        let mut chart = ChartBuilder::on(panel)
            .margin(8)
            .margin_right(20)
            .caption(titles[m], text_style(16))
            .x_label_area_size(if bottom { 42 } else { 26 })
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..end, log_axis(floor, top))?;
        let mut mesh = chart.configure_mesh();
        mesh.light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(205, 205, 205))
            .label_style(text_style(13))
            .axis_desc_style(text_style(14))
            .y_desc("latency [µs] (log scale)")
            .x_label_formatter(&tick_label)
            .y_label_formatter(&tick_label);
        if bottom {
            mesh.x_desc("tick");
        }
        mesh.draw()?;
        let mut lines: Vec<Line> = series
            .iter()
            .map(|(r, s)| Line {
                // A 0 µs value sits on the axis' floor.
                points: envelope(s)
                    .points()
                    .into_iter()
                    .map(|(x, y)| (x, y.max(floor)))
                    .collect(),
                color: r.color,
                dashed: false,
                width: 2,
            })
            .collect();
        lines.extend(deadlines.iter().map(|d| Line {
            points: vec![(0.0, *d), (end, *d)],
            color: FAILSAFE,
            dashed: true,
            width: 1,
        }));
        draw_lines(&mut chart, &lines, bitmap)?;
        // Marks rise from the floor a fifth of a decade.
        let mark_top = floor * 10f64.powf(0.2);
        for (_, s) in &series {
            for (ticks, color) in [(&s.failsafe, FAILSAFE), (&s.skipped, SKIPPED)] {
                chart.draw_series(ticks.iter().map(|k| {
                    let x = *k as f64;
                    PathElement::new(vec![(x, floor), (x, mark_top)], color.stroke_width(2))
                }))?;
            }
        }
        Ok(())
    })
}
