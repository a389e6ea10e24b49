//! The study figure (`asv study`'s `study.svg`/`.png`): the distribution of each run's RMSE
//! per path and axis, every run a dot and each law's mean with its 95 % interval, side by
//! side per disturbance case; and under each path's row the paired differences Fuzzy-PID −
//! PID with their 95 % intervals against zero, which the study table's stars come from.

use std::ops::Range;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::draw::{grid, header, stacked, text_style, AxisLabels, Entry, PALETTE, REFERENCE};
use super::Drawing;
use crate::offline::study::{Estimate, Group, StudyRow, Summary};

/// Stem of the figure's files.
pub(super) const STUDY_STEM: &str = "study";
/// Height of one row of panels, px: a path has two, its RMSEs and their differences.
const ROW_H: u32 = 240;
/// Tick labels on a value axis (plotters' default count).
const Y_LABELS: usize = 10;
/// The laws' difference the second row shows, as the summary names it.
const DIFFERENCE: &str = "Fuzzy-PID − PID";

/// The study's rows and summary, ready to draw.
pub(super) struct StudyFigure<'a> {
    rows: &'a [StudyRow],
    summary: &'a Summary,
    labels: Vec<String>,
    cases: Vec<String>,
    controllers: Vec<String>,
}

impl<'a> StudyFigure<'a> {
    pub(super) fn new(rows: &'a [StudyRow], summary: &'a Summary) -> Self {
        let mut labels = Vec::new();
        let mut cases = Vec::new();
        let mut controllers = Vec::new();
        for r in rows {
            for (list, v) in [
                (&mut labels, &r.label),
                (&mut cases, &r.case),
                (&mut controllers, &r.controller),
            ] {
                if !list.contains(v) {
                    list.push(v.clone());
                }
            }
        }
        Self {
            rows,
            summary,
            labels,
            cases,
            controllers,
        }
    }

    pub(super) fn size(&self) -> (u32, u32) {
        (1500, 90 + 2 * ROW_H * self.labels.len().max(1) as u32)
    }

    fn color(&self, controller: &str) -> RGBColor {
        let i = self
            .controllers
            .iter()
            .position(|c| c == controller)
            .unwrap_or(0);
        PALETTE[i % PALETTE.len()]
    }

    fn estimate(
        &self,
        label: &str,
        case: &str,
        controller: &str,
        metric: &str,
    ) -> Option<Estimate> {
        let group = |g: &&Group| g.controller == controller;
        find(&self.summary.groups, (label, case, metric), group)
    }

    /// Path `label`'s paired difference Fuzzy-PID − PID of `metric` in `case`.
    fn difference(&self, label: &str, case: &str, metric: &str) -> Option<Estimate> {
        find(&self.summary.differences, (label, case, metric), |_| true)
    }

    /// Where controller `k`'s dots and bar sit beside its case's tick: the laws side by side,
    /// centred on the case.
    fn offset(&self, k: usize) -> f64 {
        let n_ctl = self.controllers.len().max(1) as f64;
        (k as f64 - (n_ctl - 1.0) / 2.0) * 0.3
    }

    /// Every finite RMSE of path `label` on `axis` (0: x, 1: y, 2: ψ), as (case, controller,
    /// value) indices, in the rows' order.
    fn values(&self, label: &str, axis: usize) -> Vec<(usize, usize, f64)> {
        self.rows
            .iter()
            .filter(|r| r.label == label)
            .filter_map(|r| {
                let c = self.cases.iter().position(|c| *c == r.case)?;
                let k = self.controllers.iter().position(|k| *k == r.controller)?;
                Some((c, k, r.rmse[axis]))
            })
            .filter(|v| v.2.is_finite())
            .collect()
    }

    /// One panel: path `label`'s RMSE on one axis, a column per case, the runs' dots and each
    /// law's estimate.
    fn draw_panel<DB: DrawingBackend>(
        &self,
        panel: &DrawingArea<DB, Shift>,
        label: &str,
        (metric, desc, axis): (&str, &str, usize),
        bottom: bool,
    ) -> DrawResult<(), DB> {
        let values = self.values(label, axis);
        let (lo, hi) = padded_span(&values);
        let caption = format!("{label}: {desc}");
        let mut chart = self.chart(panel, (&caption, desc), lo..hi, bottom)?;
        self.draw_dots(&mut chart, &values)?;
        self.draw_estimates(&mut chart, label, metric)?;
        if values.is_empty() {
            note(&mut chart, "no runs", (0.0, 0.5 * (lo + hi)))?;
        }
        Ok(())
    }

    /// A panel's chart over `y` with its `caption` and grid: a column per case, the values
    /// described by `desc` and labelled in one format.
    fn chart<'p, DB: DrawingBackend>(
        &self,
        panel: &'p DrawingArea<DB, Shift>,
        (caption, desc): (&str, &str),
        y: Range<f64>,
        bottom: bool,
    ) -> DrawResult<Chart<'p, DB>, DB> {
        let cases = &self.cases;
        let mut chart = ChartBuilder::on(panel)
            .margin(8)
            .margin_right(16)
            .caption(caption, text_style(15))
            .x_label_area_size(if bottom { 40 } else { 30 })
            .y_label_area_size(70)
            .build_cartesian_2d(-0.5f64..cases.len() as f64 - 0.5, y.clone())?;
        let labels = AxisLabels::new(y, Y_LABELS);
        grid(chart.configure_mesh().disable_x_mesh(), 12, 13)
            .y_desc(desc)
            .x_labels(cases.len().max(1) * 2 + 1)
            .x_label_formatter(&|v| {
                let k = v.round();
                match (v - k).abs() < 1e-6 && k >= 0.0 {
                    true => cases.get(k as usize).cloned().unwrap_or_default(),
                    false => String::new(),
                }
            })
            .y_labels(Y_LABELS)
            .y_label_formatter(&|v| labels.label(v))
            .draw()?;
        Ok(chart)
    }

    /// One panel under path `label`'s RMSE: per case the paired difference Fuzzy-PID − PID
    /// of the metric, its mean and 95 % interval, against a dashed zero line; an interval
    /// clear of zero is a starred difference in the study table.
    fn draw_differences<DB: DrawingBackend>(
        &self,
        panel: &DrawingArea<DB, Shift>,
        label: &str,
        (metric, desc, _): (&str, &str, usize),
        bottom: bool,
    ) -> DrawResult<(), DB> {
        let found: Vec<(usize, Estimate)> = (self.cases.iter().enumerate())
            .filter_map(|(c, case)| Some((c, self.difference(label, case, metric)?)))
            .collect();
        let ends = found.iter().flat_map(|(c, e)| {
            let hw = if e.half_width.is_finite() {
                e.half_width
            } else {
                0.0
            };
            [(*c, 0, e.mean - hw), (*c, 0, e.mean + hw), (*c, 0, 0.0)]
        });
        let (lo, hi) = padded_span(&ends.collect::<Vec<_>>());
        let n_cases = self.cases.len();
        let caption = format!("{label}: {desc}, {DIFFERENCE}");
        let mut chart = self.chart(panel, (&caption, &format!("Δ {desc}")), lo..hi, bottom)?;
        chart.draw_series(DashedLineSeries::new(
            [(-0.5, 0.0), (n_cases as f64 - 0.5, 0.0)],
            6,
            4,
            ShapeStyle::from(REFERENCE).stroke_width(1),
        ))?;
        for (c, e) in &found {
            draw_interval(&mut chart, *c as f64, e, REFERENCE)?;
        }
        if found.is_empty() {
            let at = (0.5 * (n_cases as f64 - 1.0), 0.5 * (lo + hi));
            note(&mut chart, "no paired runs", at)?;
        }
        Ok(())
    }

    /// Each run's dot, spread a little sideways so that equal values stay visible.
    fn draw_dots<DB: DrawingBackend, X, Y>(
        &self,
        chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
        values: &[(usize, usize, f64)],
    ) -> DrawResult<(), DB>
    where
        X: Ranged<ValueType = f64>,
        Y: Ranged<ValueType = f64>,
    {
        let mut seen = std::collections::HashMap::<(usize, usize), usize>::new();
        for (c, k, v) in values {
            let n = seen.entry((*c, *k)).or_default();
            let jitter = ((*n % 7) as f64 - 3.0) * 0.012;
            *n += 1;
            let x = *c as f64 + self.offset(*k) + jitter;
            let color = self.color(&self.controllers[*k]);
            chart.draw_series(std::iter::once(Circle::new(
                (x, *v),
                3,
                color.mix(0.6).filled(),
            )))?;
        }
        Ok(())
    }

    /// Each law's mean per case as a bar, with its 95 % interval when the summary has one.
    fn draw_estimates<DB: DrawingBackend, X, Y>(
        &self,
        chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
        label: &str,
        metric: &str,
    ) -> DrawResult<(), DB>
    where
        X: Ranged<ValueType = f64>,
        Y: Ranged<ValueType = f64>,
    {
        for (c, case) in self.cases.iter().enumerate() {
            for (k, ctl) in self.controllers.iter().enumerate() {
                let Some(e) = self.estimate(label, case, ctl, metric) else {
                    continue;
                };
                let x = c as f64 + self.offset(k) + 0.09;
                draw_interval(chart, x, &e, self.color(ctl))?;
            }
        }
        Ok(())
    }
}

/// A study panel's chart: cases across, values up.
type Chart<'p, DB> = ChartContext<'p, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// `text` centred at `at`: what a panel with nothing to draw says.
fn note<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    text: &str,
    at: (f64, f64),
) -> DrawResult<(), DB> {
    chart.draw_series(std::iter::once(Text::new(
        text.to_string(),
        at,
        text_style(14).pos(Pos::new(HPos::Center, VPos::Center)),
    )))?;
    Ok(())
}

/// The estimate of `metric` among `groups` of path `label` in `case` that `pick` takes.
fn find(
    groups: &[Group],
    (label, case, metric): (&str, &str, &str),
    pick: impl Fn(&&Group) -> bool,
) -> Option<Estimate> {
    groups
        .iter()
        .filter(|g| g.label == label && g.case == case)
        .find(pick)
        .and_then(|g| g.metrics.get(metric).copied())
}

/// An estimate at `x`: its mean as a bar, with its 95 % interval when it has one.
fn draw_interval<DB: DrawingBackend, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    x: f64,
    e: &Estimate,
    color: RGBColor,
) -> DrawResult<(), DB>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let style = ShapeStyle::from(color).stroke_width(2);
    if e.half_width.is_finite() {
        let (a, b) = (e.mean - e.half_width, e.mean + e.half_width);
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(x, a), (x, b)],
            style,
        )))?;
        for y in [a, b] {
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(x - 0.03, y), (x + 0.03, y)],
                style,
            )))?;
        }
    }
    chart.draw_series(std::iter::once(PathElement::new(
        vec![(x - 0.05, e.mean), (x + 0.05, e.mean)],
        ShapeStyle::from(color).stroke_width(3),
    )))?;
    Ok(())
}

impl Drawing for StudyFigure<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        _bitmap: bool,
    ) -> DrawResult<(), DB> {
        root.fill(&WHITE)?;
        let mut entries: Vec<Entry> = self
            .controllers
            .iter()
            .map(|c| Entry {
                label: format!("{c} (dots: runs; bar: mean ± 95 %)"),
                color: self.color(c),
                dashed: false,
            })
            .collect();
        entries.push(Entry {
            label: format!("{DIFFERENCE}, paired by seed (bar: mean ± 95 %)"),
            color: REFERENCE,
            dashed: false,
        });
        let title = "RMSE of every run, per path, axis and case, and the laws' difference";
        let body = header(root, title, &entries)?;
        let rows = 2 * self.labels.len().max(1);
        stacked(&body, (rows, 3), |p, panel, bottom| {
            let (row, axis) = (p / 3, AXES[p % 3]);
            let Some(label) = self.labels.get(row / 2) else {
                return Ok(());
            };
            match row % 2 {
                0 => self.draw_panel(panel, label, axis, bottom),
                _ => self.draw_differences(panel, label, axis, bottom),
            }
        })
    }
}

/// The metrics of the three panels of a path: (summary key, axis description, RMSE index).
const AXES: [(&str, &str, usize); 3] = [
    ("x_rmse", "x RMSE [m]", 0),
    ("y_rmse", "y RMSE [m]", 1),
    ("psi_rmse", "ψ RMSE [rad]", 2),
];

/// The values' range padded by a tenth (at least 2 % of the largest, never flat), or 0..1
/// when there is none.
fn padded_span(values: &[(usize, usize, f64)]) -> (f64, f64) {
    let (lo, hi) = values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v.2), hi.max(v.2))
        });
    let pad = ((hi - lo) * 0.1).max(hi.abs() * 0.02).max(1e-9);
    if lo.is_finite() {
        (lo - pad, hi + pad)
    } else {
        (0.0, 1.0)
    }
}
