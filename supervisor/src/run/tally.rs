//! What the written ticks add up to: latency histograms, incident counts, swaps, and the
//! label and gains each row carries forward (`timing.json` is assembled from it).

use asv_ipc::samples::AppliedSample;
use hdrhistogram::Histogram;

use super::processes::{Epoch, Origin};
use super::recorder::Slot;
use super::timing::SwapRecord;
use crate::record::{ControllerLabel, TickRecord};
use crate::scenario::Scenario;

/// At most this many skipped ranges are listed in `timing.json` (a host that stalls all the
/// time would otherwise grow the list with the run); the count is always exact.
pub(super) const MAX_SKIPPED_RANGES: usize = 1000;

/// Running totals of the ticks written so far (`timing.json`).
pub(super) struct Tally {
    pub(super) wake: Histogram<u64>,
    pub(super) lat: Histogram<u64>,
    pub(super) s2c: Histogram<u64>,
    pub(super) comp: Histogram<u64>,
    pub(super) c2p: Histogram<u64>,
    pub(super) rows: u64,
    pub(super) lost: u64,
    pub(super) misses: u64,
    pub(super) rejected: u64,
    pub(super) skipped: u64,
    /// Skipped ticks as inclusive ranges (a few entries: one per stall of the plant).
    pub(super) skipped_ranges: Vec<[u64; 2]>,
    last_label: ControllerLabel,
    last_gains: [f64; 9],
    last_tau: Option<[f64; 3]>,
    pub(super) swaps: Vec<SwapRecord>,
}

/// What turning samples into rows needs from the supervisor.
pub(super) struct RecordContext<'a> {
    pub(super) scenario: &'a Scenario,
    pub(super) epochs: &'a [Epoch],
    pub(super) lockstep: bool,
    pub(super) t0: u64,
}

impl Tally {
    /// Nothing written yet; rows before the first command are labelled `first`.
    pub(super) fn new(first: ControllerLabel) -> Self {
        let hist = || Histogram::<u64>::new(3).expect("3 significant digits is valid");
        Self {
            wake: hist(),
            lat: hist(),
            s2c: hist(),
            comp: hist(),
            c2p: hist(),
            rows: 0,
            lost: 0,
            misses: 0,
            rejected: 0,
            skipped: 0,
            skipped_ranges: Vec::new(),
            last_label: first,
            last_gains: [0.0; 9],
            last_tau: None,
            swaps: Vec::new(),
        }
    }

    /// Adds one tick; its row, unless a sample of it was lost.
    pub(super) fn add(&mut self, slot: &Slot, ctx: &RecordContext<'_>) -> Option<TickRecord> {
        let s = ctx.scenario;
        let k = slot.k;
        let (Some(st), Some(r), Some(a)) = (slot.state, slot.reference, slot.applied) else {
            self.lost += [
                slot.state.is_none(),
                slot.reference.is_none(),
                slot.applied.is_none(),
            ]
            .iter()
            .filter(|m| **m)
            .count() as u64;
            return None;
        };
        match a.status {
            AppliedSample::STATUS_FAILSAFE_DEADLINE_MISS => self.misses += 1,
            AppliedSample::STATUS_FAILSAFE_REJECTED => self.rejected += 1,
            AppliedSample::STATUS_SKIPPED => {
                self.skipped += 1;
                let n = self.skipped_ranges.len();
                match self.skipped_ranges.last_mut() {
                    Some(r) if r[1] + 1 == k => r[1] = k,
                    _ if n < MAX_SKIPPED_RANGES => self.skipped_ranges.push([k, k]),
                    _ => {} // counted in `skipped` only
                }
            }
            _ => {}
        }
        if a.status == AppliedSample::STATUS_APPLIED {
            match slot.commands.iter().flatten().find(|c| c.epoch == a.epoch) {
                Some(c) => {
                    self.last_gains = c.gains;
                    // The supervisor checked nothing about the name: the plant applies only
                    // named commands, so this is the law's own name.
                    let label = ControllerLabel {
                        name: c.name,
                        epoch: c.epoch,
                    };
                    let origin = ctx
                        .epochs
                        .iter()
                        .find(|e| e.epoch == c.epoch)
                        .map(|e| e.origin);
                    if label.epoch != self.last_label.epoch && origin == Some(Origin::Swap) {
                        let jump = self.last_tau.map_or(0.0, |p| {
                            (0..3).map(|i| (a.tau[i] - p[i]).abs()).fold(0.0, f64::max)
                        });
                        self.swaps.push(SwapRecord {
                            tick: k,
                            from: self.last_label.to_string(),
                            to: label.to_string(),
                            command_jump: jump,
                        });
                    }
                    self.last_label = label;
                    let _ = self
                        .s2c
                        .record(c.t_receive_ns.saturating_sub(a.t_state_publish_ns));
                    let _ = self
                        .comp
                        .record(c.t_publish_ns.saturating_sub(c.t_receive_ns));
                    let _ = self
                        .c2p
                        .record(a.t_command_ns.saturating_sub(c.t_publish_ns));
                }
                None => self.lost += 1,
            }
            let _ = self
                .lat
                .record(a.t_command_ns.saturating_sub(a.t_state_publish_ns));
        }
        if !ctx.lockstep {
            let period_ns = (s.dt * 1e9).round() as u64;
            let _ = self
                .wake
                .record(a.t_wake_ns.saturating_sub(ctx.t0 + a.k * period_ns));
        }
        self.last_tau = Some(a.tau);
        self.rows += 1;
        Some(TickRecord::new(
            k,
            s.time_of(k),
            st.eta,
            st.nu,
            r.eta_ref,
            a.tau,
            self.last_gains,
            self.last_label,
        ))
    }
}
