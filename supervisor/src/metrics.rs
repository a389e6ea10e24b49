//! The paper's metrics (SPEC §4), computed from the log's rows alone so that anyone can
//! recompute them from `log.csv`.

use asv_run_folder::metrics_json::{AxisMetrics, Metrics, PositionMetrics, TimelineEntry};
use asv_run_folder::record::{ControllerLabel, TickRecord};

/// First row of the steady-state tail of `n` rows (the last 20 %, at least one row).
fn tail_start(n: u64) -> u64 {
    n - (n / 5).max(1)
}

/// Running sums of one error/command series, in exactly the order [`axis_metrics`] adds them.
#[derive(Debug, Clone, Copy, Default)]
struct AxisSums {
    sq: f64,
    m: AxisMetrics,
    prev_tau: f64,
    /// Sum of the tail's errors; `-0.0` is the neutral element `f64::sum` starts from.
    tail: f64,
}

impl AxisSums {
    fn new() -> Self {
        Self {
            tail: -0.0,
            ..Self::default()
        }
    }

    fn push(&mut self, k: u64, e: f64, tau: f64, dt: f64, in_tail: bool) {
        let t = k as f64 * dt;
        let m = &mut self.m;
        self.sq += e * e;
        m.iae += e.abs() * dt;
        m.itae += t * e.abs() * dt;
        m.max_abs = m.max_abs.max(e.abs());
        m.effort += tau.abs() * dt;
        if k > 0 {
            m.total_variation += (tau - self.prev_tau).abs();
        }
        self.prev_tau = tau;
        if in_tail {
            self.tail += e;
        }
    }

    fn finish(mut self, n: u64) -> AxisMetrics {
        let tail_len = n - tail_start(n);
        self.m.rmse = (self.sq / n as f64).sqrt();
        self.m.final_bias = self.tail / tail_len as f64;
        self.m
    }
}

/// The metrics of a log computed row by row as the log is written: memory stays constant
/// however long the run. `final_bias` needs the last 20 % of the rows, which only a known row
/// count locates: the accumulator sums the tail the planned run would have; when the run ends
/// with another row count, [`Accumulator::retail`] sums the true tail from the written log.
#[derive(Debug, Clone)]
pub struct Accumulator {
    dt: f64,
    planned: u64,
    rows: u64,
    /// x, y, ψ and the planar error (with a zero command).
    axes: [AxisSums; 4],
    /// Each controller instance's stretch of rows: first tick, last tick, instance.
    timeline: Vec<(u64, u64, ControllerLabel)>,
}

impl Accumulator {
    /// For a run of `planned` rows sampled every `dt` s.
    pub fn new(dt: f64, planned: u64) -> Self {
        Self {
            dt,
            planned,
            rows: 0,
            axes: [AxisSums::new(); 4],
            timeline: Vec::new(),
        }
    }

    /// Adds the next row.
    pub fn push(&mut self, r: &TickRecord) {
        let k = self.rows;
        let in_tail = k >= tail_start(self.planned.max(1));
        let planar = r.error[0].hypot(r.error[1]);
        for (i, axis) in self.axes.iter_mut().enumerate().take(3) {
            axis.push(k, r.error[i], r.tau[i], self.dt, in_tail);
        }
        self.axes[3].push(k, planar, 0.0, self.dt, in_tail);
        match self.timeline.last_mut() {
            Some((_, last, l)) if *l == r.controller => *last = r.k,
            _ => self.timeline.push((r.k, r.k, r.controller)),
        }
        self.rows += 1;
    }

    /// Each controller instance's stretch of the rows so far, in order: its first and last
    /// tick and the instance (what `run.json`'s timeline is built from).
    pub fn stretches(&self) -> &[(u64, u64, ControllerLabel)] {
        &self.timeline
    }

    /// Rows added so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Whether the tail sums are of the wrong rows (the run did not have its planned length),
    /// so [`Accumulator::retail`] must be given the log.
    pub fn needs_retail(&self) -> bool {
        self.rows != self.planned
    }

    /// Sums the tail again over `rows`, the same rows as were pushed (read back from the log).
    pub fn retail<E>(
        &mut self,
        rows: impl Iterator<Item = Result<TickRecord, E>>,
    ) -> Result<(), E> {
        let start = tail_start(self.rows.max(1));
        for axis in &mut self.axes {
            axis.tail = -0.0;
        }
        for row in rows.skip(start as usize) {
            let r = row?;
            for (i, axis) in self.axes.iter_mut().enumerate().take(3) {
                axis.tail += r.error[i];
            }
            self.axes[3].tail += r.error[0].hypot(r.error[1]);
        }
        self.planned = self.rows;
        Ok(())
    }

    /// The metrics, or `None` for a log without rows (there is nothing to measure, and zeros
    /// would read as a perfect run).
    pub fn finish(self, scenario: &str, complete: bool) -> Option<Metrics> {
        let n = self.rows;
        if n == 0 {
            return None;
        }
        let [x, y, psi, p] = self.axes.map(|a| a.finish(n));
        let timeline: Vec<TimelineEntry> = self
            .timeline
            .iter()
            .map(|(tick, _, l)| TimelineEntry {
                tick: *tick,
                controller: l.to_string(),
            })
            .collect();
        Some(Metrics {
            scenario: scenario.to_string(),
            controller: timeline_label(timeline.iter().map(|e| (e.tick, e.controller.as_str()))),
            controller_timeline: timeline,
            complete,
            duration_s: n as f64 * self.dt,
            ticks: n,
            x,
            y,
            psi,
            position: PositionMetrics {
                rmse: p.rmse,
                iae: p.iae,
            },
        })
    }
}

/// The timeline in words, from `(first tick, instance)` pairs such as `(311, "fuzzy-pid#2")`:
/// `pid`, `pid → fuzzy-pid at tick 311`; an instance of the kind already running (a restart,
/// or a swap to the same kind) is named with its epoch, `pid → pid#2 at tick 500`.
pub fn timeline_label<'a>(timeline: impl IntoIterator<Item = (u64, &'a str)>) -> String {
    let mut s = String::new();
    let mut prev: Option<&str> = None;
    for (tick, instance) in timeline {
        let kind = instance.split('#').next().unwrap_or(instance);
        match prev {
            None => s.push_str(kind),
            Some(p) if p == kind => s.push_str(&format!(" → {instance} at tick {tick}")),
            Some(_) => s.push_str(&format!(" → {kind} at tick {tick}")),
        }
        prev = Some(kind);
    }
    s
}

/// Computes one axis' metrics from errors `e` and commands `tau` sampled every `dt` s from
/// `t = 0`.
pub fn axis_metrics(e: &[f64], tau: &[f64], dt: f64) -> AxisMetrics {
    let n = e.len() as u64;
    if n == 0 {
        return AxisMetrics::default();
    }
    let mut a = AxisSums::new();
    for (k, (&ek, &tk)) in e.iter().zip(tau).enumerate() {
        let k = k as u64;
        a.push(k, ek, tk, dt, k >= tail_start(n));
    }
    a.finish(n)
}

/// All metrics of a complete run held in memory; `None` without rows.
pub fn compute(scenario: &str, records: &[TickRecord], dt: f64) -> Option<Metrics> {
    let mut acc = Accumulator::new(dt, records.len() as u64);
    for r in records {
        acc.push(r);
    }
    acc.finish(scenario, true)
}

/// A readable table of the metrics, for the terminal: each axis with its units (`e` the
/// error's, `τ` the command's), each column as wide as its widest value.
pub fn table(m: &Metrics) -> String {
    use crate::table::{Align, Table};
    let partial = if m.complete { "" } else { " (partial)" };
    let mut s = format!(
        "{} / {}: {} ticks, {} s{partial}\n",
        m.scenario, m.controller, m.ticks, m.duration_s
    );
    let mut t = Table::new(
        &[[Align::Left; 2].as_slice(), &[Align::Right; 7]].concat(),
        &[
            "axis",
            "units [e; τ]",
            "RMSE [e]",
            "IAE [e·s]",
            "ITAE [e·s²]",
            "max|e| [e]",
            "final bias [e]",
            "effort [τ·s]",
            "TV(τ) [τ]",
        ],
    );
    for (name, units, a) in [
        ("x", "m; N", &m.x),
        ("y", "m; N", &m.y),
        ("ψ", "rad; N·m", &m.psi),
    ] {
        t.row(vec![
            name.into(),
            units.into(),
            format!("{:.6}", a.rmse),
            format!("{:.4}", a.iae),
            format!("{:.2}", a.itae),
            format!("{:.4}", a.max_abs),
            format!("{:.6}", a.final_bias),
            format!("{:.2}", a.effort),
            format!("{:.2}", a.total_variation),
        ]);
    }
    t.row(vec![
        "position".into(),
        "m".into(),
        format!("{:.6}", m.position.rmse),
        format!("{:.4}", m.position.iae),
    ]);
    s.push_str(&t.render());
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use asv_controller::ControllerKind;

    /// `axis_metrics` as it was before the metrics streamed, verbatim: the reference the
    /// accumulator must match bit for bit.
    fn axis_metrics_in_memory(e: &[f64], tau: &[f64], dt: f64) -> AxisMetrics {
        let n = e.len();
        if n == 0 {
            return AxisMetrics::default();
        }
        let mut m = AxisMetrics::default();
        let mut sq = 0.0;
        for (k, (&ek, &tk)) in e.iter().zip(tau).enumerate() {
            let t = k as f64 * dt;
            sq += ek * ek;
            m.iae += ek.abs() * dt;
            m.itae += t * ek.abs() * dt;
            m.max_abs = m.max_abs.max(ek.abs());
            m.effort += tk.abs() * dt;
            if k > 0 {
                m.total_variation += (tk - tau[k - 1]).abs();
            }
        }
        m.rmse = (sq / n as f64).sqrt();
        let tail_start = n - (n / 5).max(1);
        let tail = &e[tail_start..];
        m.final_bias = tail.iter().sum::<f64>() / tail.len() as f64;
        m
    }

    fn bits(m: &AxisMetrics) -> [u64; 7] {
        [
            m.rmse,
            m.iae,
            m.itae,
            m.max_abs,
            m.final_bias,
            m.effort,
            m.total_variation,
        ]
        .map(f64::to_bits)
    }

    /// A reproducible pseudo-random row sequence (an LCG; no dependency needed).
    fn rows(n: u64) -> Vec<TickRecord> {
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        (0..n)
            .map(|k| {
                let mut r = TickRecord::new(
                    k,
                    k as f64 * 0.01,
                    [next(), next(), next()],
                    [0.0; 3],
                    [next(), next(), next()],
                    [next() * 50.0, next() * 50.0, next()],
                    [0.0; 9],
                    ControllerLabel::builtin(ControllerKind::Pid, 1),
                );
                if k % 7 == 3 {
                    r.error[2] = -0.0; // signed zeros must survive the sums
                }
                r
            })
            .collect()
    }

    fn in_memory(records: &[TickRecord], dt: f64) -> [AxisMetrics; 4] {
        let col = |f: &dyn Fn(&TickRecord) -> f64| records.iter().map(f).collect::<Vec<f64>>();
        let axis =
            |i: usize| axis_metrics_in_memory(&col(&|r| r.error[i]), &col(&|r| r.tau[i]), dt);
        let planar = col(&|r| r.error[0].hypot(r.error[1]));
        let p = axis_metrics_in_memory(&planar, &vec![0.0; planar.len()], dt);
        [axis(0), axis(1), axis(2), p]
    }

    fn streamed(m: &Metrics) -> [AxisMetrics; 4] {
        let p = AxisMetrics {
            rmse: m.position.rmse,
            iae: m.position.iae,
            ..AxisMetrics::default()
        };
        [m.x, m.y, m.psi, p]
    }

    #[test]
    fn streaming_matches_the_in_memory_metrics_bit_for_bit() {
        for n in [1u64, 2, 4, 5, 6, 9, 10, 11, 99, 1000, 12_345] {
            let records = rows(n);
            let want = in_memory(&records, 0.01);
            let got = compute("s", &records, 0.01).expect("rows");
            for (i, (w, g)) in want.iter().zip(streamed(&got)).enumerate() {
                let (mut w, mut g) = (bits(w), bits(&g));
                if i == 3 {
                    // Only RMSE and IAE of the planar error are reported.
                    (w, g) = ([w[0], w[1], 0, 0, 0, 0, 0], [g[0], g[1], 0, 0, 0, 0, 0]);
                }
                assert_eq!(w, g, "n = {n}, axis {i}");
            }
            assert_eq!(got.ticks, n);
        }
    }

    #[test]
    fn a_run_shorter_than_planned_gets_its_true_tail_from_the_log() {
        let records = rows(777);
        let mut acc = Accumulator::new(0.01, 10_000);
        for r in &records {
            acc.push(r);
        }
        assert!(acc.needs_retail());
        acc.retail(records.iter().map(|r| Ok::<_, ()>(*r)))
            .expect("rows in memory");
        let got = acc.finish("s", false).expect("rows");
        assert!(!got.complete);
        let want = in_memory(&records, 0.01);
        assert_eq!(bits(&want[0]), bits(&got.x));
        assert_eq!(bits(&want[2]), bits(&got.psi));
    }

    #[test]
    fn metrics_json_reads_back_as_written() {
        let mut records = rows(1000);
        for r in &mut records[400..] {
            r.controller = ControllerLabel::builtin(ControllerKind::FuzzyPid, 2);
        }
        let m = compute("circular", &records, 0.01).expect("rows");
        let text = serde_json::to_string_pretty(&m).expect("serialising");
        let back: Metrics = serde_json::from_str(&text).expect("reading back");
        assert_eq!(back, m);
        assert_eq!(bits(&back.x), bits(&m.x), "every float exactly");
        assert_eq!(serde_json::to_string_pretty(&back).expect("again"), text);
    }

    #[test]
    fn metrics_json_from_before_runs_were_marked_reads_as_complete() {
        let m = compute("s", &rows(10), 0.01).expect("rows");
        let mut v = serde_json::to_value(&m).expect("serialising");
        let obj = v.as_object_mut().expect("an object");
        obj.remove("complete");
        obj.remove("controller_timeline");
        let back: Metrics = serde_json::from_value(v).expect("an older metrics.json reads");
        assert!(back.complete);
        assert!(back.controller_timeline.is_empty());
        assert_eq!(back.x, m.x);
    }

    #[test]
    fn no_rows_give_no_metrics() {
        assert_eq!(compute("s", &[], 0.01), None);
        assert_eq!(Accumulator::new(0.01, 100).finish("s", false), None);
    }

    #[test]
    fn the_timeline_names_every_instance_from_the_rows() {
        let mut records = rows(30);
        let label = ControllerLabel::builtin;
        for r in &mut records[10..] {
            r.controller = label(ControllerKind::FuzzyPid, 2);
        }
        for r in &mut records[20..] {
            r.controller = label(ControllerKind::FuzzyPid, 3);
        }
        let m = compute("s", &records, 0.01).expect("rows");
        assert_eq!(
            m.controller,
            "pid → fuzzy-pid at tick 10 → fuzzy-pid#3 at tick 20"
        );
        let ticks: Vec<(u64, &str)> = m
            .controller_timeline
            .iter()
            .map(|e| (e.tick, e.controller.as_str()))
            .collect();
        assert_eq!(
            ticks,
            [(0, "pid#1"), (10, "fuzzy-pid#2"), (20, "fuzzy-pid#3")]
        );
        assert!(table(&m).starts_with(
            "s / pid → fuzzy-pid at tick 10 → fuzzy-pid#3 at tick 20: 30 ticks, 0.3 s\n"
        ));
        assert_eq!(
            compute("s", &records[..5], 0.01).expect("rows").controller,
            "pid"
        );
    }

    #[test]
    fn hand_computed_sequence() {
        // e = 1, −1, 2, −2, 0 at dt = 0.5; τ = 0, 2, −2, 2, 2.
        let e = [1.0, -1.0, 2.0, -2.0, 0.0];
        let tau = [0.0, 2.0, -2.0, 2.0, 2.0];
        let m = axis_metrics(&e, &tau, 0.5);
        assert!((m.rmse - (10.0f64 / 5.0).sqrt()).abs() < 1e-15);
        assert_eq!(m.iae, 3.0); // (1+1+2+2+0)·0.5
        assert_eq!(
            m.itae,
            0.5 * (0.0 * 1.0 + 0.5 * 1.0 + 1.0 * 2.0 + 1.5 * 2.0)
        ); // 2.75
        assert_eq!(m.max_abs, 2.0);
        assert_eq!(m.final_bias, 0.0); // last 20 % of 5 ticks: the last one
        assert_eq!(m.effort, 4.0); // (0+2+2+2+2)·0.5
        assert_eq!(m.total_variation, 2.0 + 4.0 + 4.0 + 0.0);
    }

    #[test]
    fn final_bias_is_the_tail_mean() {
        let e: Vec<f64> = (0..100).map(|k| if k >= 80 { 0.5 } else { 9.0 }).collect();
        let m = axis_metrics(&e, &vec![0.0; 100], 0.01);
        assert_eq!(m.final_bias, 0.5);
        let neg: Vec<f64> = e.iter().map(|v| -v).collect();
        assert_eq!(axis_metrics(&neg, &vec![0.0; 100], 0.01).final_bias, -0.5);
    }

    #[test]
    fn constant_error_gives_closed_forms() {
        let n = 1000;
        let dt = 0.01;
        let m = axis_metrics(&vec![-0.3; n], &vec![1.0; n], dt);
        assert!((m.rmse - 0.3).abs() < 1e-12);
        assert!((m.iae - 3.0).abs() < 1e-9);
        // Σ k·dt·0.3·dt = 0.3·dt²·n(n−1)/2
        assert!((m.itae - 0.3 * dt * dt * (n * (n - 1) / 2) as f64).abs() < 1e-9);
        assert!((m.effort - 10.0).abs() < 1e-9);
        assert_eq!(m.total_variation, 0.0);
    }

    /// Large values widen their column instead of running into the next one, every row's
    /// columns end where the header's do, and the units say what each number is.
    #[test]
    fn the_table_keeps_large_values_apart_and_aligned() {
        let axis = |scale: f64| AxisMetrics {
            rmse: 1.482719 * scale,
            iae: 1301.074 * scale,
            itae: 432013.31 * scale,
            max_abs: 2.2378,
            final_bias: -0.036346,
            effort: 330642.9 * scale,
            total_variation: 1171.0,
        };
        let m = Metrics {
            scenario: "circular".into(),
            controller: "pid".into(),
            controller_timeline: vec![],
            complete: true,
            duration_s: 1000.0,
            ticks: 100_000,
            x: axis(1.0),
            y: axis(10.0),
            psi: axis(1000.0),
            position: PositionMetrics {
                rmse: 0.078852,
                iae: 72.7971,
            },
        };
        let text = table(&m);
        let lines: Vec<&str> = text.lines().collect();
        assert!(lines[1].contains("ITAE [e·s²]") && lines[1].contains("effort [τ·s]"));
        assert!(lines[4].starts_with("ψ ") && lines[4].contains("rad; N·m"));
        assert!(lines[4].contains("432013310.00  "), "{text}");
        assert!(lines[4].contains("  330642900.00"), "{text}");
        // Right-aligned numbers: each value ends where its column's header ends.
        let labels = [
            "RMSE [e]",
            "IAE [e·s]",
            "ITAE [e·s²]",
            "max|e| [e]",
            "final bias [e]",
        ];
        let labels = labels.iter().chain(&["effort [τ·s]", "TV(τ) [τ]"]);
        for label in labels {
            let at = lines[1].find(label).expect("a header label");
            let end = lines[1][..at].chars().count() + label.chars().count();
            for row in &lines[2..5] {
                let chars: Vec<char> = row.chars().collect();
                assert!(chars[end - 1] != ' ', "{label}: {text}");
                assert!(chars.get(end).is_none_or(|c| *c == ' '), "{label}: {text}");
            }
        }
    }
}
