//! The recorder: every sample of every tick, held in a bounded ring until all of a tick has
//! arrived, then written as one log row in tick order (or counted as lost), with the running
//! totals `timing.json` is assembled from.

use std::collections::HashMap;

use anyhow::Result;
use asv_ipc::samples::{AppliedSample, CommandSample, ReferenceSample, StateSample};
use asv_ipc::RECORDER_BUFFER;

use super::slots::{CommandSlot, Slot};
use super::tally::{RecordContext, Tally};
use asv_run_folder::record::{ControllerLabel, TickRecord};

/// Ticks the recorder holds before writing them: a few of the 4096-sample buffers it drains,
/// so every sample still in flight for a tick has a slot, and memory is bounded whatever the
/// run's length.
const WINDOW: u64 = 4 * RECORDER_BUFFER as u64;
/// Ticks a tick waits behind the newest applied one before it is written. Every sample of
/// tick `k` is published before `applied_k`, but a publisher preempted half-way through
/// delivering to its subscribers may reach the recorder late; in realtime this is 10 s.
const SETTLE_TICKS: u64 = 1024;

/// Everything received, in a ring of [`WINDOW`] ticks: a tick is written to the log (or
/// counted as lost) once the drain after its applied command has passed, since every sample
/// of a tick is published before that tick's applied command.
pub(super) struct Recorder {
    ticks: u64,
    slots: Vec<Slot>,
    /// Ticks below this are written (or lost); their slots are free.
    written: u64,
    /// `applied_done` at the previous [`Recorder::flush`].
    mark: u64,
    final_seen: bool,
    applied_done: u64,
    /// Commands received per epoch (a standby's shadow commands count too).
    commands_by_epoch: HashMap<u32, u64>,
    /// `(first tick, epoch)` at every change of the applied command's epoch.
    applied_epochs: Vec<(u64, u32)>,
    /// Epochs the plant may apply next (a pending swap's, the fallback's): their commands
    /// are never replaced by a standby's.
    expected: [Option<u32>; 2],
    /// What the written ticks add up to.
    tally: Tally,
}

impl Recorder {
    pub(super) fn new(ticks: u64, first: ControllerLabel) -> Self {
        Self {
            ticks,
            slots: (0..ticks.min(WINDOW)).map(Slot::empty).collect(),
            written: 0,
            mark: 0,
            final_seen: false,
            applied_done: 0,
            commands_by_epoch: HashMap::new(),
            applied_epochs: Vec::new(),
            expected: [None; 2],
            tally: Tally::new(first),
        }
    }

    /// Every tick below this has had its applied command received.
    pub(super) fn applied_done(&self) -> u64 {
        self.applied_done
    }

    /// Commands received from `epoch` so far (a standby's shadow commands count too).
    pub(super) fn commands_from(&self, epoch: u32) -> u64 {
        self.commands_by_epoch.get(&epoch).copied().unwrap_or(0)
    }

    /// Names the epochs the plant may apply next, besides the active one: a pending swap's
    /// and the remote controller's fallback.
    pub(super) fn expect(&mut self, pending: Option<u32>, fallback: Option<u32>) {
        self.expected = [pending, fallback];
    }

    /// What the written ticks add up to.
    pub(super) fn tally(&self) -> &Tally {
        &self.tally
    }

    pub(super) fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The slot of tick `k`, emptied for it if it held an older tick; `None` outside the
    /// window (already written, or too far ahead: such a sample is lost).
    fn slot_mut(&mut self, k: u64) -> Option<&mut Slot> {
        if k < self.written || k >= self.written + WINDOW || k >= self.ticks {
            return None;
        }
        let slot = &mut self.slots[(k % WINDOW) as usize];
        if slot.k != k {
            *slot = Slot::empty(k);
        }
        Some(slot)
    }

    /// What is held of tick `k`.
    pub(super) fn slot(&self, k: u64) -> Option<&Slot> {
        self.slots
            .get((k % WINDOW) as usize)
            .filter(|s| s.k == k && k >= self.written)
    }

    /// The applied command of tick `k`, while the recorder still holds it.
    pub(super) fn applied_at(&self, k: u64) -> Option<AppliedSample> {
        self.slot(k).and_then(|s| s.applied)
    }

    /// Whether the plant has applied a command of `epoch` (epochs need not rise with time: a
    /// scheduled swap may follow a newer restart).
    pub(super) fn has_applied(&self, epoch: u32) -> bool {
        self.applied_epochs.iter().any(|(_, e)| *e == epoch)
    }

    /// First tick of the current stretch of ticks applied from `epoch` or a newer one (0 if
    /// none).
    pub(super) fn epoch_since(&self, epoch: u32) -> u64 {
        self.applied_epochs
            .iter()
            .rev()
            .take_while(|(_, e)| *e >= epoch)
            .last()
            .map_or(0, |(k, _)| *k)
    }

    pub(super) fn state(&mut self, s: StateSample) {
        if s.is_final() {
            self.final_seen = true;
        } else if let Some(slot) = self.slot_mut(s.k) {
            slot.state = Some(s);
        }
    }

    pub(super) fn reference(&mut self, r: ReferenceSample) {
        if let Some(slot) = self.slot_mut(r.k) {
            slot.reference = Some(r);
        }
    }

    pub(super) fn applied(&mut self, a: AppliedSample) {
        if a.k >= self.ticks {
            return;
        }
        if let Some(slot) = self.slot_mut(a.k) {
            slot.applied = Some(a);
        }
        self.applied_done = self.applied_done.max(a.k + 1);
        if self
            .applied_epochs
            .last()
            .is_none_or(|(_, e)| *e != a.epoch)
        {
            self.applied_epochs.push((a.k, a.epoch));
        }
    }

    pub(super) fn command(&mut self, c: CommandSample) {
        *self.commands_by_epoch.entry(c.epoch).or_insert(0) += 1;
        let active = self.applied_epochs.last().map(|(_, e)| *e);
        let expected = self.expected;
        let protected = |e: u32| active == Some(e) || expected.contains(&Some(e));
        let Some(slot) = self.slot_mut(c.k) else {
            return;
        };
        let slots = &mut slot.commands;
        let cmd = CommandSlot {
            epoch: c.epoch,
            name: c.name,
            gains: c.gains,
            t_receive_ns: c.t_receive_ns,
            t_publish_ns: c.t_publish_ns,
        };
        // Several instances command the same tick (standbys shadow the active one); keep
        // the ones the plant may apply.
        if let Some(s) = slots
            .iter_mut()
            .find(|s| s.is_none_or(|s| s.epoch == c.epoch))
        {
            *s = Some(cmd);
        } else if let Some(s) = slots
            .iter_mut()
            .rev()
            .find(|s| s.is_some_and(|s| !protected(s.epoch)))
        {
            *s = Some(cmd);
        }
    }

    pub(super) fn complete(&self) -> bool {
        self.applied_done >= self.ticks() && self.final_seen
    }

    /// Writes the ticks whose applied command came before the previous drain and
    /// [`SETTLE_TICKS`] before the newest (all their samples have arrived by now).
    pub(super) fn flush(
        &mut self,
        ctx: &RecordContext<'_>,
        sink: &mut dyn FnMut(&TickRecord) -> Result<()>,
    ) -> Result<()> {
        let upto = self
            .mark
            .min(self.applied_done.saturating_sub(SETTLE_TICKS));
        self.mark = self.applied_done;
        self.write_until(upto, ctx, sink)
    }

    /// Writes (or counts as lost) every tick below `upto`.
    pub(super) fn write_until(
        &mut self,
        upto: u64,
        ctx: &RecordContext<'_>,
        sink: &mut dyn FnMut(&TickRecord) -> Result<()>,
    ) -> Result<()> {
        while self.written < upto {
            let k = self.written;
            let slot = self.slot(k).copied().unwrap_or(Slot::empty(k));
            self.written += 1;
            if let Some(r) = self.tally.add(&slot, ctx) {
                sink(&r)?;
            }
        }
        Ok(())
    }
}

/// The recorder's four inputs: pollers, so the loop never pays a wake-up for the recorder,
/// each with room for [`RECORDER_BUFFER`] samples between drains.
pub(super) struct Inputs {
    pub(super) state: asv_ipc::Poller<StateSample>,
    pub(super) reference: asv_ipc::Poller<ReferenceSample>,
    pub(super) command: asv_ipc::Poller<CommandSample>,
    pub(super) applied: asv_ipc::Poller<AppliedSample>,
}

impl Inputs {
    pub(super) fn open(session: &asv_ipc::Session) -> Result<Self> {
        Ok(Self {
            state: session.poller(RECORDER_BUFFER)?,
            reference: session.poller(RECORDER_BUFFER)?,
            command: session.poller(RECORDER_BUFFER)?,
            applied: session.poller(RECORDER_BUFFER)?,
        })
    }

    /// Hands everything received to `rec` (the last collection before a run ends).
    pub(super) fn drain_into(&self, rec: &mut Recorder) -> Result<()> {
        self.state.drain(&mut |v| rec.state(v))?;
        self.reference.drain(&mut |v| rec.reference(v))?;
        self.command.drain(&mut |v| rec.command(v))?;
        self.applied.drain(&mut |v| rec.applied(v))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::tally::MAX_SKIPPED_RANGES;
    use super::*;
    use asv_node::scenario::Scenario;
    use std::path::Path;

    fn scenario(seconds: f64) -> Scenario {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/circular.toml");
        Scenario::load(&path)
            .expect("the shipped scenario loads")
            .with_duration(seconds)
            .expect("a valid duration")
    }

    /// Feeds every sample of ticks `ks` as the loop processes publish them.
    fn feed(rec: &mut Recorder, ks: std::ops::Range<u64>) {
        for k in ks {
            feed_tick(rec, k, AppliedSample::STATUS_APPLIED, true);
        }
    }

    /// Feeds tick `k` with its applied `status`, and its command if `command`.
    fn feed_tick(rec: &mut Recorder, k: u64, status: u32, command: bool) {
        let f = k as f64;
        rec.state(StateSample {
            k,
            eta: [f, 0.0, 0.0],
            ..StateSample::default()
        });
        rec.reference(ReferenceSample {
            k,
            eta_ref: [f + 1.0, 0.0, 0.0],
            ..ReferenceSample::default()
        });
        if command {
            rec.command(CommandSample {
                k,
                epoch: 1,
                gains: [f; 9],
                ..CommandSample::default()
            });
        }
        rec.applied(AppliedSample {
            k,
            epoch: 1,
            status,
            tau: [f, 0.0, 0.0],
            ..AppliedSample::default()
        });
    }

    /// Writes every tick below `upto`; the ticks of the rows written.
    fn write(rec: &mut Recorder, s: &Scenario, upto: u64) -> Vec<u64> {
        let ctx = RecordContext {
            scenario: s,
            epochs: &[],
            lockstep: true,
            t0: 0,
        };
        let mut rows = Vec::new();
        rec.write_until(upto, &ctx, &mut |r: &TickRecord| {
            rows.push(r.k);
            Ok(())
        })
        .expect("sink accepts");
        rows
    }

    #[test]
    fn a_run_longer_than_the_window_is_written_in_order_in_bounded_memory() {
        let s = scenario(500.0); // 50,000 ticks, three times the window
        let ticks = s.ticks();
        let mut rec = Recorder::new(
            ticks,
            ControllerLabel::builtin(asv_controller::ControllerKind::Pid, 1),
        );
        let ctx = RecordContext {
            scenario: &s,
            epochs: &[],
            lockstep: true,
            t0: 0,
        };
        let mut written = Vec::new();
        let mut sink = |r: &TickRecord| {
            written.push((r.k, r.eta[0], r.gains[0], r.tau[0]));
            Ok(())
        };
        let mut k = 0;
        while k < ticks {
            let next = (k + 3000).min(ticks);
            feed(&mut rec, k..next);
            rec.flush(&ctx, &mut sink).expect("sink accepts");
            assert!(rec.applied_done - rec.written <= 2 * 3000 + SETTLE_TICKS);
            k = next;
        }
        rec.write_until(rec.applied_done, &ctx, &mut sink)
            .expect("sink accepts");
        assert_eq!(rec.slots.len() as u64, WINDOW);
        assert_eq!(rec.tally.lost, 0);
        assert_eq!(written.len() as u64, ticks);
        for (i, (k, x, gain, tau)) in written.iter().enumerate() {
            let f = i as f64;
            assert_eq!((*k, *x, *gain, *tau), (i as u64, f, f, f));
        }
    }

    #[test]
    fn a_sample_for_a_written_tick_is_dropped_and_the_gap_counted() {
        let s = scenario(20.0);
        let mut rec = Recorder::new(
            s.ticks(),
            ControllerLabel::builtin(asv_controller::ControllerKind::Pid, 1),
        );
        let ctx = RecordContext {
            scenario: &s,
            epochs: &[],
            lockstep: true,
            t0: 0,
        };
        let mut rows = 0u64;
        let mut sink = |_: &TickRecord| {
            rows += 1;
            Ok(())
        };
        feed(&mut rec, 0..10);
        rec.applied(AppliedSample {
            k: 12,
            epoch: 1,
            ..AppliedSample::default()
        });
        rec.write_until(13, &ctx, &mut sink).expect("sink accepts");
        // Ticks 10 and 11 had nothing (3 samples each), 12 only its applied command.
        assert_eq!(rec.tally.lost, 3 + 3 + 2);
        feed(&mut rec, 5..6); // too late: its tick is written
        assert!(rec.slot(5).is_none());
        assert_eq!(rows, 10);
    }

    #[test]
    fn gaps_in_k_are_counted_as_lost_samples_and_the_rest_written_in_order() {
        let s = scenario(20.0);
        let mut rec = Recorder::new(
            s.ticks(),
            ControllerLabel::builtin(asv_controller::ControllerKind::Pid, 1),
        );
        feed(&mut rec, 0..10);
        feed(&mut rec, 15..20); // 10..15 never arrive
        feed(&mut rec, 21..25); // nor 20
        let rows = write(&mut rec, &s, 25);
        // State, reference and applied command of each of the six missing ticks.
        assert_eq!(rec.tally.lost, 6 * 3);
        assert_eq!(rec.tally.rows, 19);
        let want: Vec<u64> = (0..10).chain(15..20).chain(21..25).collect();
        assert_eq!(rows, want);
    }

    #[test]
    fn an_applied_tick_without_its_command_is_written_and_the_command_counted_lost() {
        let s = scenario(20.0);
        let mut rec = Recorder::new(
            s.ticks(),
            ControllerLabel::builtin(asv_controller::ControllerKind::Pid, 1),
        );
        feed(&mut rec, 0..3);
        feed_tick(&mut rec, 3, AppliedSample::STATUS_APPLIED, false);
        feed(&mut rec, 4..6);
        assert_eq!(write(&mut rec, &s, 6), (0..6).collect::<Vec<_>>());
        assert_eq!(rec.tally.lost, 1);
    }

    /// Six standbys shadow the active controller; the plant applies the active one's
    /// command, then the swapped-in one's: neither is pushed out, whatever the order.
    #[test]
    fn the_applied_and_the_expected_commands_outlast_any_number_of_standbys() {
        let s = scenario(20.0);
        let mut rec = Recorder::new(
            s.ticks(),
            ControllerLabel::builtin(asv_controller::ControllerKind::Pid, 1),
        );
        feed(&mut rec, 0..3);
        rec.expect(Some(7), None);
        for k in 3..6 {
            rec.state(StateSample {
                k,
                ..StateSample::default()
            });
            rec.reference(ReferenceSample {
                k,
                ..ReferenceSample::default()
            });
            // Shadow commands arrive in any order (local and bridged publishers interleave).
            for epoch in [3, 5, 2, 1, 4, 6, 7] {
                rec.command(CommandSample {
                    k,
                    epoch,
                    gains: [epoch as f64; 9],
                    ..CommandSample::default()
                });
            }
            let epoch = if k < 5 { 1 } else { 7 };
            rec.applied(AppliedSample {
                k,
                epoch,
                status: AppliedSample::STATUS_APPLIED,
                ..AppliedSample::default()
            });
        }
        let mut gains = Vec::new();
        let ctx = RecordContext {
            scenario: &s,
            epochs: &[],
            lockstep: true,
            t0: 0,
        };
        rec.write_until(6, &ctx, &mut |r: &TickRecord| {
            gains.push(r.gains[0]);
            Ok(())
        })
        .expect("rows are written");
        assert_eq!(rec.tally.lost, 0);
        assert_eq!(gains, [0.0, 1.0, 2.0, 1.0, 1.0, 7.0]);
        assert_eq!(rec.commands_from(4), 3, "every shadow command is counted");
    }

    #[test]
    fn skipped_ranges_are_capped_and_the_skipped_count_stays_exact() {
        let extra = 10;
        let ticks = 2 * (MAX_SKIPPED_RANGES as u64 + extra);
        let s = scenario(ticks as f64 * 0.01 + 1.0);
        let mut rec = Recorder::new(
            s.ticks(),
            ControllerLabel::builtin(asv_controller::ControllerKind::Pid, 1),
        );
        // Three skipped ticks in a row are one range; after that every other tick is skipped.
        for k in 0..3 {
            feed_tick(&mut rec, k, AppliedSample::STATUS_SKIPPED, false);
        }
        for k in 3..ticks {
            let status = if k % 2 == 0 {
                AppliedSample::STATUS_SKIPPED
            } else {
                AppliedSample::STATUS_APPLIED
            };
            feed_tick(&mut rec, k, status, status == AppliedSample::STATUS_APPLIED);
        }
        let rows = write(&mut rec, &s, ticks);
        assert_eq!(rows.len() as u64, ticks, "a skipped tick is still a row");
        assert_eq!(rec.tally.lost, 0);
        assert_eq!(rec.tally.skipped, 3 + (ticks - 4) / 2);
        let ranges = &rec.tally.skipped_ranges;
        assert_eq!(ranges.len(), MAX_SKIPPED_RANGES);
        assert_eq!(ranges[0], [0, 2]);
        assert_eq!(ranges[1], [4, 4]);
        let last = 2 * MAX_SKIPPED_RANGES as u64;
        assert_eq!(ranges[MAX_SKIPPED_RANGES - 1], [last, last]);
    }
}
