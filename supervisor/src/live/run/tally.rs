//! What the written ticks add up to: latency histograms, incident counts, swaps, and the
//! label and gains each row carries forward (`timing.json` is assembled from it).

use asv_ipc::samples::AppliedSample;
use asv_node::tick::TickSchedule;

use super::epochs::{Epoch, Origin};
use super::slots::{CommandSlot, Slot};
use asv_node::scenario::Scenario;
use asv_node::wire::status_from_wire;
use asv_run_folder::record::{
    ControllerLabel, LawName, TickRecord, TickTiming, TimingHistograms, Verdict,
};
use asv_run_folder::timing_json::SwapRecord;

/// At most this many skipped ranges are listed in `timing.json` (a host that stalls all the
/// time would otherwise grow the list with the run); the count is always exact.
pub(super) const MAX_SKIPPED_RANGES: usize = 1000;

/// Running totals of the ticks written so far (`timing.json`).
pub(super) struct Tally {
    /// The latencies of the written rows, as `timing.csv` holds them.
    pub(super) hist: TimingHistograms,
    /// `command_deadline · dt` in ns, once a tick is written.
    pub(super) command_budget_ns: Option<u64>,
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
    /// `max_i |τ_k − τ_{k−1}|` of the last [`JUMPS_BEFORE`] ticks, oldest first: what a
    /// swap's jump is set beside.
    recent_jumps: std::collections::VecDeque<f64>,
    pub(super) swaps: Vec<SwapRecord>,
}

/// Ticks before a swap whose largest command change its jump is compared with.
pub const JUMPS_BEFORE: usize = 100;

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
        Self {
            hist: TimingHistograms::default(),
            command_budget_ns: None,
            rows: 0,
            lost: 0,
            misses: 0,
            rejected: 0,
            skipped: 0,
            skipped_ranges: Vec::new(),
            last_label: first,
            last_gains: [0.0; 9],
            last_tau: None,
            recent_jumps: std::collections::VecDeque::with_capacity(JUMPS_BEFORE),
            swaps: Vec::new(),
        }
    }

    /// Adds one tick; its row (with its `timing.csv` row), unless a sample of it was lost.
    /// The histograms are filled from that same timing row, so `timing.csv` and
    /// `timing.json` hold the same values.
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
        // Our plant sends no other status: an applied sample that says something else is
        // not one we can record.
        let Some(verdict) = status_from_wire(a.status) else {
            self.lost += 1;
            return None;
        };
        let schedule = TickSchedule::new(ctx.t0, s.dt, s.realtime.command_deadline);
        self.command_budget_ns = Some(schedule.command_budget_ns);
        self.count(k, verdict);
        let mut timing = TickTiming {
            tick: k,
            wake_lateness_ns: (!ctx.lockstep).then(|| schedule.lateness_ns(k, a.t_wake_ns)),
            state_to_controller_ns: None,
            compute_ns: None,
            command_to_plant_ns: None,
            state_to_cmd_ns: None,
            verdict,
            epoch: a.epoch,
        };
        if verdict == Verdict::Applied {
            match slot.commands.iter().flatten().find(|c| c.epoch == a.epoch) {
                Some(c) => {
                    self.follow(k, c, &a, ctx);
                    timing.state_to_controller_ns =
                        Some(c.t_receive_ns.saturating_sub(a.t_state_publish_ns));
                    timing.compute_ns = Some(c.t_publish_ns.saturating_sub(c.t_receive_ns));
                    timing.command_to_plant_ns =
                        Some(a.t_command_ns.saturating_sub(c.t_publish_ns));
                }
                None => self.lost += 1,
            }
            timing.state_to_cmd_ns = Some(a.t_command_ns.saturating_sub(a.t_state_publish_ns));
        }
        self.hist.record(&timing);
        self.remember_tau(a.tau);
        self.rows += 1;
        Some(
            TickRecord::new(
                k,
                s.time_of(k),
                st.eta,
                st.nu,
                r.eta_ref,
                a.tau,
                self.last_gains,
                self.last_label,
            )
            .with_timing(timing),
        )
    }

    /// Counts tick `k`'s incident, if any; a skipped tick extends the last skipped range or
    /// opens one (up to [`MAX_SKIPPED_RANGES`]).
    fn count(&mut self, k: u64, verdict: Verdict) {
        match verdict {
            Verdict::DeadlineMiss => self.misses += 1,
            Verdict::Rejected => self.rejected += 1,
            Verdict::Skipped => {
                self.skipped += 1;
                let n = self.skipped_ranges.len();
                match self.skipped_ranges.last_mut() {
                    Some(r) if r[1] + 1 == k => r[1] = k,
                    _ if n < MAX_SKIPPED_RANGES => self.skipped_ranges.push([k, k]),
                    _ => {} // counted in `skipped` only
                }
            }
            Verdict::Applied => {}
        }
    }

    /// The applied command `c` of tick `k` names the row's law and gains from here on; a
    /// change of epoch by a swap, a remote swap or a fallback is recorded as a swap, with
    /// its jump in tau beside the largest change of the ticks before.
    fn follow(&mut self, k: u64, c: &CommandSlot, a: &AppliedSample, ctx: &RecordContext<'_>) {
        self.last_gains = c.gains;
        // The plant applies only named commands, so this is the law's own name.
        let label = ControllerLabel {
            name: LawName::or_unknown(c.name.as_str()),
            epoch: c.epoch,
        };
        let origin = ctx
            .epochs
            .iter()
            .find(|e| e.epoch == c.epoch)
            .map(|e| e.origin);
        let handed = matches!(
            origin,
            Some(Origin::Swap | Origin::Remote | Origin::Fallback)
        );
        if label.epoch != self.last_label.epoch && handed {
            self.swaps.push(SwapRecord {
                tick: k,
                from: self.last_label.to_string(),
                to: label.to_string(),
                command_jump: jump(self.last_tau, a.tau),
                largest_change_before: self.recent_jumps.iter().copied().fold(0.0, f64::max),
            });
        }
        self.last_label = label;
    }

    /// Keeps the change from the previous tau in the last [`JUMPS_BEFORE`] ticks', and `tau`
    /// as the previous one.
    fn remember_tau(&mut self, tau: [f64; 3]) {
        if self.last_tau.is_some() {
            if self.recent_jumps.len() == JUMPS_BEFORE {
                self.recent_jumps.pop_front();
            }
            self.recent_jumps.push_back(jump(self.last_tau, tau));
        }
        self.last_tau = Some(tau);
    }
}

/// `max_i |τ_i − previous_i|` (0 without a previous command).
fn jump(previous: Option<[f64; 3]>, tau: [f64; 3]) -> f64 {
    previous.map_or(0.0, |p| {
        (0..3).map(|i| (tau[i] - p[i]).abs()).fold(0.0, f64::max)
    })
}

#[cfg(test)]
mod tests {
    use super::super::slots::CommandSlot;
    use super::*;
    use asv_ipc::samples::{AppliedSample, ControllerName, ReferenceSample, StateSample};
    use std::path::Path;

    const PERIOD: u64 = 10_000_000;

    /// Tick `k` as the plant and the controller stamp it: state at `t_k + 100`, command
    /// received 1 µs later, published 2 µs after that, held by the plant 3 µs after that.
    fn slot(k: u64, status: u32, command: bool) -> Slot {
        let t_k = 1_000 + k * PERIOD;
        let applied = status == AppliedSample::STATUS_APPLIED;
        Slot {
            k,
            state: Some(StateSample {
                k,
                ..StateSample::default()
            }),
            reference: Some(ReferenceSample {
                k,
                ..ReferenceSample::default()
            }),
            applied: Some(AppliedSample {
                k,
                epoch: 1,
                status,
                t_wake_ns: t_k + 50 + k,
                t_state_publish_ns: t_k + 100,
                t_command_ns: if applied { t_k + 6_100 } else { 0 },
                ..AppliedSample::default()
            }),
            commands: [
                command.then_some(CommandSlot {
                    epoch: 1,
                    name: ControllerName::new("pid").expect("a valid name"),
                    gains: [0.0; 9],
                    t_receive_ns: t_k + 1_100,
                    t_publish_ns: t_k + 3_100,
                }),
                None,
                None,
                None,
            ],
        }
    }

    #[test]
    fn each_row_carries_the_values_its_histograms_got_and_its_verdict() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/circular.toml");
        let s = Scenario::load(&path).expect("the shipped scenario loads");
        let ctx = RecordContext {
            scenario: &s,
            epochs: &[],
            lockstep: false,
            t0: 1_000,
        };
        let mut tally = Tally::new(ControllerLabel::builtin(
            asv_controller::ControllerKind::Pid,
            1,
        ));
        let slots = [
            slot(0, AppliedSample::STATUS_APPLIED, true),
            slot(1, AppliedSample::STATUS_APPLIED, false),
            slot(2, AppliedSample::STATUS_FAILSAFE_DEADLINE_MISS, false),
            slot(3, AppliedSample::STATUS_SKIPPED, false),
            slot(4, AppliedSample::STATUS_FAILSAFE_REJECTED, true),
            slot(5, 99, true),
        ];
        let rows: Vec<TickTiming> = slots
            .iter()
            .filter_map(|sl| tally.add(sl, &ctx))
            .map(|r| r.timing.expect("a recorded row has its timing"))
            .collect();
        let none = TickTiming {
            tick: 0,
            wake_lateness_ns: None,
            state_to_controller_ns: None,
            compute_ns: None,
            command_to_plant_ns: None,
            state_to_cmd_ns: None,
            verdict: Verdict::Applied,
            epoch: 1,
        };
        let failsafe = |tick, verdict| TickTiming {
            tick,
            wake_lateness_ns: Some(50 + tick),
            verdict,
            ..none
        };
        assert_eq!(
            rows,
            vec![
                TickTiming {
                    wake_lateness_ns: Some(50),
                    state_to_controller_ns: Some(1_000),
                    compute_ns: Some(2_000),
                    command_to_plant_ns: Some(3_000),
                    state_to_cmd_ns: Some(6_000),
                    ..none
                },
                // Applied, but its command never reached the recorder.
                TickTiming {
                    tick: 1,
                    wake_lateness_ns: Some(51),
                    state_to_cmd_ns: Some(6_000),
                    ..none
                },
                failsafe(2, Verdict::DeadlineMiss),
                failsafe(3, Verdict::Skipped),
                failsafe(4, Verdict::Rejected),
            ],
            "tick 5's status is not one the plant sends: not recorded"
        );
        let mut from_rows = TimingHistograms::default();
        rows.iter().for_each(|r| from_rows.record(r));
        assert_eq!(tally.hist, from_rows);
        assert_eq!((tally.misses, tally.skipped, tally.rejected), (1, 1, 1));
        assert_eq!((tally.rows, tally.lost), (5, 2));
        assert_eq!(tally.command_budget_ns, Some(8_000_000));
    }
}
