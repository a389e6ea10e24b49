//! Drawing primitives shared by every figure: the font, the palette, the title-and-legend
//! header, lines decimated for drawing, time panels, and [`stacked`], the one way a figure is
//! cut into panels.

use std::ops::Range;
use std::sync::OnceLock;

use plotters::chart::MeshStyle;
use plotters::coord::combinators::{LogCoord, WithKeyPoints};
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::ReportError;

/// DejaVu Sans 2.37 (Bitstream Vera license, `assets/DejaVuSans-LICENSE.txt`).
static FONT_TTF: &[u8] = include_bytes!("../../../assets/DejaVuSans.ttf");

/// The family name the font is registered under (plotters' default family).
pub(super) const FONT: &str = "sans-serif";

/// Time buckets of a time-series line; each keeps its minimum and maximum, so chattering and
/// spikes survive the decimation.
pub(super) const TIME_BUCKETS: usize = 1200;

/// tab10: distinct on white and for the common colour-vision deficiencies.
pub(super) const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];
pub(super) const REFERENCE: RGBColor = RGBColor(0, 0, 0);

/// One line of a chart.
pub(super) struct Line {
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
    pub dashed: bool,
    /// Stroke width, px.
    pub width: u32,
}

/// Stroke width of run `i` of `n` overlaid: the first drawn is the widest, so that a later
/// run on the same values leaves it visible as a border.
pub(super) fn overlay_width(i: usize, n: usize) -> u32 {
    (2 + n.saturating_sub(i + 1)).min(6) as u32
}

/// A vertical marker across a time panel: a swap or a restart.
pub(super) struct Mark {
    pub x: f64,
    pub color: RGBColor,
    /// Written at the top of the panel, beside the line.
    pub label: String,
}

/// A horizontal limit line (an actuator limit), drawn dashed in [`LIMIT`] and labelled;
/// a limit far beyond the data is named in the caption instead of squashing the data.
pub(super) struct Limit {
    pub y: f64,
    pub label: String,
}

/// Colour of limit lines.
pub(super) const LIMIT: RGBColor = RGBColor(200, 30, 30);

/// What one panel against time shows.
pub(super) struct Panel<'a> {
    pub caption: &'a str,
    pub y_desc: &'a str,
    pub t: Range<f64>,
    pub lines: &'a [Line],
    pub marks: &'a [Mark],
    pub limits: &'a [Limit],
    /// The last row: it carries the `t [s]` description.
    pub x_desc: bool,
    /// A panel of a grid wider than one column: smaller type.
    pub small: bool,
}

/// One entry of a figure's legend.
pub(super) struct Entry {
    pub label: String,
    pub color: RGBColor,
    pub dashed: bool,
}

pub(super) fn text_style(size: u32) -> TextStyle<'static> {
    TextStyle::from((FONT, size).into_font()).color(&BLACK)
}

/// Draws the title and the legend (wrapped into rows) across the top; returns the area below.
pub(super) fn header<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    entries: &[Entry],
) -> DrawResult<DrawingArea<DB, Shift>, DB> {
    let (w, _) = root.dim_in_pixel();
    let w = w as i32;
    let font = text_style(15);
    let swatch = 28;
    let gap = 24;
    let row_h = 22;
    // Lay the entries out in rows no wider than the figure.
    let mut rows: Vec<Vec<(usize, i32)>> = vec![Vec::new()];
    let mut widths = vec![0i32];
    for (i, e) in entries.iter().enumerate() {
        let (tw, _) = root.estimate_text_size(&e.label, &font)?;
        let item = swatch + 6 + tw as i32;
        let row = rows.len() - 1;
        if widths[row] > 0 && widths[row] + gap + item > w - 40 {
            rows.push(Vec::new());
            widths.push(0);
        }
        let row = rows.len() - 1;
        if widths[row] > 0 {
            widths[row] += gap;
        }
        rows[row].push((i, item));
        widths[row] += item;
    }
    let legend_rows = if entries.is_empty() { 0 } else { rows.len() };
    let height = 40 + legend_rows as i32 * row_h + 6;
    let (head, body) = root.split_vertically(height);
    head.draw(&Text::new(
        title.to_string(),
        (w / 2, 10),
        text_style(20).pos(Pos::new(HPos::Center, VPos::Top)),
    ))?;
    for (r, row) in rows.iter().enumerate().take(legend_rows) {
        let mut x = (w - widths[r]) / 2;
        let y = 40 + r as i32 * row_h + row_h / 2;
        for &(i, item) in row {
            let e = &entries[i];
            let style = ShapeStyle::from(e.color).stroke_width(2);
            let seg = vec![(x, y), (x + swatch, y)];
            if e.dashed {
                head.draw(&DashedPathElement::new(seg, 6, 4, style))?;
            } else {
                head.draw(&PathElement::new(seg, style))?;
            }
            head.draw(&Text::new(
                e.label.clone(),
                (x + swatch + 6, y),
                font.clone().pos(Pos::new(HPos::Left, VPos::Center)),
            ))?;
            x += item + gap;
        }
    }
    Ok(body)
}

/// Keeps at most about `2·TIME_BUCKETS` points: per bucket of consecutive samples its minimum
/// and its maximum (in time order; one sample where they are one, a flat bucket), plus the
/// first and the last sample.
pub(super) fn decimate(t: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    let n = t.len().min(y.len());
    if n <= 2 * TIME_BUCKETS {
        return t.iter().copied().zip(y.iter().copied()).take(n).collect();
    }
    let size = n.div_ceil(TIME_BUCKETS);
    let mut out = Vec::with_capacity(2 * TIME_BUCKETS + 2);
    out.push((t[0], y[0]));
    let mut start = 0;
    while start < n {
        let end = (start + size).min(n);
        let (mut lo, mut hi) = (start, start);
        for i in start..end {
            if y[i] < y[lo] {
                lo = i;
            }
            if y[i] > y[hi] {
                hi = i;
            }
        }
        let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        // A flat bucket (a == b) keeps its one sample: dropping it drew a constant stretch
        // (a gain before a swap) as a ramp from t = 0 to the first bucket that moved.
        let picks = if a == b { &[a][..] } else { &[a, b][..] };
        for &i in picks.iter().filter(|&&i| i > 0) {
            out.push((t[i], y[i]));
        }
        start = end;
    }
    if out.last().map(|p| p.0) != Some(t[n - 1]) {
        out.push((t[n - 1], y[n - 1]));
    }
    out
}

/// A padded range holding every point's `y` (`x` when `horizontal`).
pub(super) fn value_range(lines: &[Line], horizontal: bool) -> Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for l in lines {
        for &(x, y) in &l.points {
            let v = if horizontal { x } else { y };
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    padded(lo, hi)
}

fn padded(lo: f64, hi: f64) -> Range<f64> {
    if !(lo.is_finite() && hi.is_finite()) {
        return -1.0..1.0;
    }
    let span = hi - lo;
    let flat = span <= 1e-9 * lo.abs().max(hi.abs()).max(1e-12);
    if flat {
        let pad = (lo.abs() * 0.1).max(0.1);
        return (lo - pad)..(hi + pad);
    }
    (lo - 0.05 * span)..(hi + 0.05 * span)
}

/// Limits within this factor of the data's largest magnitude are drawn; others are named in
/// the caption.
const LIMIT_IN_VIEW: f64 = 3.0;

/// Draws one panel of lines against time, with its markers and limits.
pub(super) fn time_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
    bitmap: bool,
) -> DrawResult<(), DB> {
    let (small, x_desc) = (p.small, p.x_desc);
    let data = value_range(p.lines, false);
    let biggest = data.start.abs().max(data.end.abs());
    let (shown, hidden): (Vec<&Limit>, Vec<&Limit>) = p
        .limits
        .iter()
        .partition(|l| l.y.abs() <= LIMIT_IN_VIEW * biggest);
    let mut caption = p.caption.to_string();
    if let Some(l) = hidden.first() {
        caption = format!("{caption} ({}, off scale)", l.label);
    }
    let y = with_limits(data, &shown);
    let (cap, lab, desc) = if small { (14, 12, 13) } else { (16, 13, 14) };
    let mut chart = ChartBuilder::on(area)
        .margin(8)
        .margin_right(20)
        .caption(caption, text_style(cap))
        .x_label_area_size(if x_desc { 42 } else { 26 })
        .y_label_area_size(if small { 58 } else { 64 })
        .build_cartesian_2d(p.t.clone(), y.clone())?;
    let (t, y_desc, lines) = (p.t.clone(), p.y_desc, p.lines);
    let mut mesh = chart.configure_mesh();
    grid(&mut mesh, lab, desc)
        .y_desc(y_desc)
        .x_labels(if small { 6 } else { 11 })
        .y_labels(if small { 6 } else { 8 })
        .x_label_formatter(&tick_label)
        .y_label_formatter(&tick_label);
    if x_desc {
        mesh.x_desc("t [s]");
    }
    mesh.draw()?;
    let frame = Frame { t, y, lab };
    draw_limits(&mut chart, &shown, &frame)?;
    draw_lines(&mut chart, lines, bitmap)?;
    draw_marks(&mut chart, p.marks, &frame)
}

/// A time panel's extent and label size, for what is drawn over its lines.
pub(super) struct Frame {
    pub t: Range<f64>,
    pub y: Range<f64>,
    /// Label font size, px.
    pub lab: u32,
}

/// The data's range `data`, widened (with a little padding) to hold the `shown` limits.
fn with_limits(data: Range<f64>, shown: &[&Limit]) -> Range<f64> {
    if shown.is_empty() {
        return data;
    }
    let lo = shown.iter().map(|l| l.y).fold(data.start, f64::min);
    let hi = shown.iter().map(|l| l.y).fold(data.end, f64::max);
    let pad = 0.04 * (hi - lo);
    (lo - pad)..(hi + pad)
}

/// Each shown limit dashed across the panel, its label beside the line at the right end
/// (inside the panel, clear of the start transient).
fn draw_limits<DB: DrawingBackend, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    shown: &[&Limit],
    f: &Frame,
) -> DrawResult<(), DB>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let (t, y, lab) = (&f.t, &f.y, f.lab);
    let label_at = |x: f64, v: f64, text: &str, color: &'static RGBColor, anchor| {
        Text::new(
            text.to_string(),
            (x, v),
            text_style(lab).color(color).pos(anchor),
        )
    };
    for l in shown {
        let style = ShapeStyle::from(LIMIT).stroke_width(1);
        chart.draw_series(DashedLineSeries::new(
            [(t.start, l.y), (t.end, l.y)],
            9,
            4,
            style,
        ))?;
        // Beside the line, inside the panel, at the right end (clear of the start transient).
        let v = l.y + 0.015 * (y.end - y.start);
        let anchor = Pos::new(HPos::Right, VPos::Bottom);
        chart.draw_series(std::iter::once(label_at(
            t.end, v, &l.label, &LIMIT, anchor,
        )))?;
    }
    Ok(())
}

/// The swaps and restarts as dotted verticals over the lines, each named at the top: every
/// time panel's markers, the timing figure's too.
pub(super) fn draw_marks<DB: DrawingBackend, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    marks: &[Mark],
    f: &Frame,
) -> DrawResult<(), DB>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let (y, lab) = (&f.y, f.lab);
    for m in marks {
        let style = ShapeStyle::from(m.color).stroke_width(1);
        chart.draw_series(DashedLineSeries::new(
            [(m.x, y.start), (m.x, y.end)],
            3,
            3,
            style,
        ))?;
        chart.draw_series(std::iter::once(Text::new(
            format!(" {}", m.label),
            (m.x, y.end),
            text_style(lab)
                .color(&m.color)
                .pos(Pos::new(HPos::Left, VPos::Top)),
        )))?;
    }
    Ok(())
}

/// The grid every chart has: light and bold lines in two greys, tick labels of `label` px
/// and axis descriptions of `desc` px; so that all figures look alike.
pub(super) fn grid<'m, 'a, 'b, X, Y, DB>(
    mesh: &'m mut MeshStyle<'a, 'b, X, Y, DB>,
    label: u32,
    desc: u32,
) -> &'m mut MeshStyle<'a, 'b, X, Y, DB>
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
    DB: DrawingBackend,
{
    mesh.light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(205, 205, 205))
        .label_style(text_style(label))
        .axis_desc_style(text_style(desc))
}

pub(super) fn draw_lines<DB: DrawingBackend, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    lines: &[Line],
    bitmap: bool,
) -> DrawResult<(), DB>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    for l in lines {
        if l.dashed {
            let style = ShapeStyle::from(l.color).stroke_width(l.width);
            chart.draw_series(DashedLineSeries::new(l.points.iter().copied(), 7, 5, style))?;
        } else {
            let style = ShapeStyle::from(l.color).stroke_width(l.width);
            if bitmap {
                chart.draw_series(
                    l.points
                        .windows(2)
                        .map(|w| PathElement::new(vec![w[0], w[1]], style)),
                )?;
            } else {
                chart.draw_series(LineSeries::new(l.points.iter().copied(), style))?;
            }
        }
    }
    Ok(())
}

/// Axis tick labels: few significant digits, no float noise.
pub(super) fn tick_label(v: &f64) -> String {
    let a = v.abs();
    if a == 0.0 || a < 1e-12 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{v:.1e}")
    } else {
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".into()
        } else {
            s.to_string()
        }
    }
}

/// How one axis' tick labels read: one format for the whole axis (scientific only where
/// every label is below 1e-3 or from 1e5 up) with the fewest decimals that keep its labels
/// distinct and exact; [`tick_label`], which picks a precision per value, repeated labels
/// on a narrow axis (0.0023, 0.0023) and mixed `2.0e-4` with `0.001` on one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct AxisLabels {
    decimals: usize,
    scientific: bool,
}

impl AxisLabels {
    /// The format of an axis over `range` labelled at most at `count` points, placed as the
    /// mesh places them.
    pub(super) fn new(range: Range<f64>, count: usize) -> Self {
        use plotters::coord::types::RangedCoordf64;
        let points = RangedCoordf64::from(range).key_points(count);
        let biggest = points.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let scientific = biggest >= 1e5 || (biggest > 0.0 && biggest < 1e-3);
        let step = points
            .windows(2)
            .map(|w| w[1] - w[0])
            .fold(f64::INFINITY, f64::min);
        let tolerance = 1e-6 * if step.is_finite() { step } else { biggest };
        let fits = |f: &AxisLabels| {
            let labels: Vec<String> = points.iter().map(|v| f.label(v)).collect();
            let exact = points
                .iter()
                .zip(&labels)
                .all(|(v, l)| l.parse::<f64>().is_ok_and(|x| (x - v).abs() <= tolerance));
            exact && labels.windows(2).all(|w| w[0] != w[1])
        };
        (0..=12)
            .map(|decimals| AxisLabels {
                decimals,
                scientific,
            })
            .find(fits)
            .unwrap_or(AxisLabels {
                decimals: 12,
                scientific,
            })
    }

    /// `v` in the axis' format; zero as `0`.
    pub(super) fn label(&self, v: &f64) -> String {
        let d = self.decimals;
        let s = match self.scientific {
            true => format!("{v:.d$e}"),
            false => format!("{v:.d$}"),
        };
        let mantissa = s.split('e').next().unwrap_or_default();
        match mantissa.trim_start_matches('-').trim_matches(['0', '.']) {
            "" => "0".into(),
            _ => s,
        }
    }
}

/// A bar's value, three significant digits at most (`1372`, `85.5`, `0.11`).
pub(super) fn bar_label(v: f64) -> String {
    match v.abs() {
        a if a >= 100.0 => format!("{v:.0}"),
        a if a >= 10.0 => format!("{v:.1}"),
        _ => format!("{v:.2}"),
    }
}

/// A log-scaled latency axis over `lo..hi`, labelled at 1, 2 and 5 of each decade.
pub(super) fn log_axis(lo: f64, hi: f64) -> WithKeyPoints<LogCoord<f64>> {
    (lo..hi)
        .log_scale()
        .with_key_points(decades(lo, hi, &[1.0, 2.0, 5.0]))
        .with_light_points(decades(
            lo,
            hi,
            &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0],
        ))
}

/// The values `m·10^k` (m from `mantissas`) inside `lo..=hi`, ascending.
pub(super) fn decades(lo: f64, hi: f64, mantissas: &[f64]) -> Vec<f64> {
    let mut out = Vec::new();
    if !(lo > 0.0 && hi > lo && hi.is_finite()) {
        return out;
    }
    let mut k = lo.log10().floor() as i32;
    while 10f64.powi(k) <= hi {
        for m in mantissas {
            let v = m * 10f64.powi(k);
            if (lo..=hi).contains(&v) {
                out.push(v);
            }
        }
        k += 1;
    }
    out
}

/// Registers the embedded font once per process.
pub(super) fn register_font() -> Result<(), ReportError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED
        .get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, FONT_TTF).is_ok());
    if ok {
        Ok(())
    } else {
        Err(ReportError::Font)
    }
}

/// Cuts `area` into a `rows × cols` grid and draws panel `p` (row-major) with
/// `panel(p, area, bottom)`; `bottom` is true on the last row, which carries the shared
/// x-axis description. Every multi-panel figure is laid out by this.
pub(super) fn stacked<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (rows, cols): (usize, usize),
    mut panel: impl FnMut(usize, &DrawingArea<DB, Shift>, bool) -> DrawResult<(), DB>,
) -> DrawResult<(), DB> {
    for (p, a) in area.split_evenly((rows, cols)).iter().enumerate() {
        panel(p, a, p / cols + 1 == rows)?;
    }
    Ok(())
}

/// `text` centred in `area`: what a panel shows when it has nothing to draw.
pub(super) fn centred_note<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
) -> DrawResult<(), DB> {
    let (w, h) = area.dim_in_pixel();
    area.draw(&Text::new(
        text,
        (w as i32 / 2, h as i32 / 2),
        text_style(15).pos(Pos::new(HPos::Center, VPos::Center)),
    ))
}

/// The smallest and largest of the positive, finite `values` (`(∞, 0)` when there is none):
/// a log axis can show only these.
pub(super) fn positive_span(values: impl Iterator<Item = f64>) -> (f64, f64) {
    values
        .filter(|v| *v > 0.0 && v.is_finite())
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        })
}

/// `title` at the top of `panel` and `why` in its middle: a panel with nothing to draw.
pub(super) fn titled_note<DB: DrawingBackend>(
    panel: &DrawingArea<DB, Shift>,
    title: &str,
    why: &str,
) -> DrawResult<(), DB> {
    panel.draw(&Text::new(
        title,
        (panel.dim_in_pixel().0 as i32 / 2, 12),
        text_style(16).pos(Pos::new(HPos::Center, VPos::Top)),
    ))?;
    centred_note(panel, why)
}
