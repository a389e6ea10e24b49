//! One run's `timing.csv` as the figures draw it: every tick's wake-up lateness and
//! state→cmd latency in buckets of consecutive ticks (their minimum and maximum, and whether a
//! failsafe fell in them), so a run of any length reads into bounded memory and a single late
//! tick still shows; and state→cmd in log-spaced bins for the latency histogram.

use std::io;
use std::path::Path;

use super::draw::TIME_BUCKETS;
use super::files::{line_error, open_optional};
use super::ReportError;
use asv_run_folder::record::{TimingReader, Verdict};

/// A value at a tick.
type At = (u64, f64);

/// One latency over a run: per bucket of ticks, its smallest and largest value with their
/// ticks.
#[derive(Debug, Clone, Default)]
pub(super) struct Envelope {
    /// `(bucket, (tick, min), (tick, max))`, buckets ascending.
    pub(super) buckets: Vec<(u64, At, At)>,
}

impl Envelope {
    pub(super) fn add(&mut self, bucket: u64, tick: u64, v: f64) {
        match self.buckets.last_mut() {
            Some((b, lo, hi)) if *b == bucket => {
                if v < lo.1 {
                    *lo = (tick, v);
                }
                if v > hi.1 {
                    *hi = (tick, v);
                }
            }
            _ => self.buckets.push((bucket, (tick, v), (tick, v))),
        }
    }

    /// The extremes as one line, in tick order.
    #[cfg(test)]
    pub(super) fn points(&self) -> Vec<(f64, f64)> {
        let mut out = Vec::with_capacity(2 * self.buckets.len());
        for (_, lo, hi) in &self.buckets {
            let (a, b) = if lo.0 <= hi.0 { (lo, hi) } else { (hi, lo) };
            out.push((a.0 as f64, a.1));
            if a.0 != b.0 {
                out.push((b.0 as f64, b.1));
            }
        }
        out
    }

    /// Halves the resolution: buckets `2i` and `2i + 1` become bucket `i`.
    fn coarsen(&mut self) {
        let old = std::mem::take(&mut self.buckets);
        for (b, lo, hi) in old {
            self.add(b / 2, lo.0, lo.1);
            self.add(b / 2, hi.0, hi.1);
        }
    }

    /// At most `most` buckets, halving the resolution as often as it takes: a figure draws
    /// fewer buckets than a run is read into, so that its line reads instead of filling.
    pub(super) fn coarsened(&self, most: usize) -> Envelope {
        let mut e = self.clone();
        while e.buckets.len() > most.max(1) {
            e.coarsen();
        }
        e
    }

    /// Each bucket's smallest and largest value with their ticks, buckets ascending.
    pub(super) fn extremes(&self) -> impl Iterator<Item = (At, At)> + '_ {
        self.buckets.iter().map(|(_, lo, hi)| (*lo, *hi))
    }

    pub(super) fn values(&self) -> impl Iterator<Item = f64> + '_ {
        self.buckets.iter().flat_map(|(_, lo, hi)| [lo.1, hi.1])
    }
}

/// What the figure shows of one run's `timing.csv`.
#[derive(Debug, Clone, Default)]
pub(super) struct TickSeries {
    /// Wake-up lateness, µs.
    pub(super) wake: Envelope,
    /// state→cmd, µs.
    pub(super) latency: Envelope,
    /// The first tick of every bucket holding a deadline miss or a rejected command.
    pub(super) failsafe: Vec<u64>,
    /// The first tick of every bucket holding a skipped tick.
    pub(super) skipped: Vec<u64>,
    /// One past the last tick.
    pub(super) end: u64,
    /// Ticks per bucket.
    pub(super) size: u64,
    /// state→cmd in log-spaced bins ([`hist_bin`]), for the latency figure's histogram.
    pub(super) hist: Vec<u64>,
}

/// The histogram's bins: [`HIST_PER_DECADE`] per decade from 10^[`HIST_LO_EXP`] µs over
/// [`HIST_DECADES`] decades, values outside clamped into the first and last.
pub(super) const HIST_LO_EXP: i32 = -1;
/// Decades the histogram spans (0.1 µs to 1 s).
pub(super) const HIST_DECADES: usize = 7;
/// Bins per decade.
pub(super) const HIST_PER_DECADE: usize = 10;
/// Bins in all.
pub(super) const HIST_BINS: usize = HIST_DECADES * HIST_PER_DECADE;

/// The bin of `us` µs.
pub(super) fn hist_bin(us: f64) -> usize {
    let x = (us.max(1e-12).log10() - f64::from(HIST_LO_EXP)) * HIST_PER_DECADE as f64;
    (x.floor().max(0.0) as usize).min(HIST_BINS - 1)
}

/// The lower edge of bin `i`, µs.
pub(super) fn hist_edge(i: usize) -> f64 {
    10f64.powf(f64::from(HIST_LO_EXP) + i as f64 / HIST_PER_DECADE as f64)
}

/// Notes `tick` in `marks` unless its bucket is noted already.
fn mark(marks: &mut Vec<u64>, size: u64, tick: u64) {
    if marks.last().is_none_or(|m| m / size != tick / size) {
        marks.push(tick);
    }
}

impl TickSeries {
    /// Doubles the bucket size once a file holds more ticks than its log said (a folder
    /// whose files do not belong together), so memory stays bounded whatever the file.
    fn coarsen(&mut self) {
        self.size *= 2;
        self.wake.coarsen();
        self.latency.coarsen();
        for marks in [&mut self.failsafe, &mut self.skipped] {
            let old = std::mem::take(marks);
            old.into_iter().for_each(|k| mark(marks, self.size, k));
        }
    }
}

/// Reads `path` (`timing.csv`) of a run of about `rows` ticks; `None` if it does not exist
/// (a run written before it was recorded, or not a multi-process run).
pub(super) fn read_ticks(path: &Path, rows: u64) -> Result<Option<TickSeries>, ReportError> {
    let Some(file) = open_optional(path)? else {
        return Ok(None);
    };
    let mut s = TickSeries {
        size: rows.div_ceil(TIME_BUCKETS as u64).max(1),
        hist: vec![0; HIST_BINS],
        ..TickSeries::default()
    };
    for row in TimingReader::new(io::BufReader::with_capacity(1 << 16, file)) {
        let t = row.map_err(|e| line_error(path, e))?;
        while t.tick / s.size >= 2 * TIME_BUCKETS as u64 {
            s.coarsen();
        }
        let (k, bucket, size) = (t.tick, t.tick / s.size, s.size);
        if let Some(v) = t.wake_lateness_ns {
            s.wake.add(bucket, k, v as f64 / 1e3);
        }
        if let Some(v) = t.state_to_cmd_ns {
            s.latency.add(bucket, k, v as f64 / 1e3);
            s.hist[hist_bin(v as f64 / 1e3)] += 1;
        }
        match t.verdict {
            Verdict::DeadlineMiss | Verdict::Rejected => mark(&mut s.failsafe, size, k),
            Verdict::Skipped => mark(&mut s.skipped, size, k),
            Verdict::Applied => {}
        }
        s.end = k + 1;
    }
    Ok(Some(s))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_envelope_keeps_each_buckets_extremes_in_tick_order() {
        let mut e = Envelope::default();
        for (k, v) in [(0, 5.0), (1, 1.0), (2, 9.0), (3, 4.0), (4, 4.0)] {
            e.add(k / 3, k, v);
        }
        assert_eq!(e.points(), vec![(1.0, 1.0), (2.0, 9.0), (3.0, 4.0)]);
        let mut marks = Vec::new();
        for k in [0, 2, 3, 7, 8] {
            mark(&mut marks, 3, k);
        }
        assert_eq!(marks, vec![0, 3, 7]);
    }

    #[test]
    fn a_file_longer_than_its_log_is_read_into_bounded_buckets() {
        use asv_run_folder::record::{TickTiming, TimingWriter};
        let tmp = tempfile::tempdir().expect("temp dir");
        let path = tmp.path().join("timing.csv");
        let mut w = TimingWriter::new(Vec::new()).expect("a Vec accepts");
        let n = 100 * TIME_BUCKETS as u64;
        for k in 0..n {
            w.row(&TickTiming {
                tick: k,
                wake_lateness_ns: Some(k),
                state_to_controller_ns: None,
                compute_ns: None,
                command_to_plant_ns: None,
                state_to_cmd_ns: None,
                verdict: if k % 2 == 0 {
                    Verdict::Skipped
                } else {
                    Verdict::Rejected
                },
                epoch: 1,
            })
            .expect("a Vec accepts");
        }
        std::fs::write(&path, w.finish().expect("flushes")).expect("writing");
        // The log said 10 rows: buckets of one tick, until the file proves longer.
        let s = read_ticks(&path, 10).expect("reads").expect("exists");
        let limit = 2 * TIME_BUCKETS;
        assert!(s.wake.buckets.len() <= limit, "{}", s.wake.buckets.len());
        assert!(s.failsafe.len() <= limit && s.skipped.len() <= limit);
        assert_eq!(s.end, n);
        let points = s.wake.points();
        assert_eq!(points.first(), Some(&(0.0, 0.0)));
        assert_eq!(points.last(), Some(&((n - 1) as f64, (n - 1) as f64 / 1e3)));
    }
}
