//! Whether the loop still runs: signs of life of every process, and what the plant's applied
//! commands say about the active controller (hung, or commanding garbage).

use std::collections::HashMap;

use asv_ipc::samples::{AppliedSample, ReadySample, StateSample};
use hdrhistogram::Histogram;

use super::recorder::Recorder;

/// Consecutive rejected commands (non-finite or out of range) after which a live controller
/// is declared failed and replaced. Deadline misses alone never are: a controller that is
/// merely late is counted, and only one that is silent for `realtime.hang_timeout` is hung.
const REJECTED_TICKS_BEFORE_RESTART: u64 = 5;

/// When each process last showed it is alive (CLOCK_MONOTONIC ns): a controller epoch by a
/// command or a heartbeat, the plant by a tick or a heartbeat. A controller is only blamed
/// for silence while the plant is running and asking.
#[derive(Debug, Default)]
pub(super) struct Liveness {
    controllers: HashMap<u32, u64>,
    plant: u64,
}

impl Liveness {
    pub(super) fn controller(&mut self, epoch: u32, now: u64) {
        self.controllers.insert(epoch, now);
    }

    /// The plant applied a command (or skipped a tick).
    pub(super) fn plant(&mut self, now: u64) {
        self.plant = now;
    }

    /// A ready sample or heartbeat.
    pub(super) fn ready(&mut self, r: &ReadySample, now: u64) {
        match r.process {
            ReadySample::CONTROLLER => self.controller(r.epoch, now),
            ReadySample::PLANT => self.plant = now,
            _ => {}
        }
    }

    /// Silence is measured from `t0` (tick 0) on, not from the start-up.
    pub(super) fn start_at(&mut self, t0: u64) {
        for t in self.controllers.values_mut() {
            *t = (*t).max(t0);
        }
        self.plant = self.plant.max(t0);
    }

    /// How long controller `epoch` has been silent at `now`.
    pub(super) fn controller_silent_ns(&self, epoch: u32, now: u64) -> u64 {
        now.saturating_sub(self.controllers.get(&epoch).copied().unwrap_or(0))
    }

    /// How long the plant has been silent at `now`.
    fn plant_silent_ns(&self, now: u64) -> u64 {
        now.saturating_sub(self.plant)
    }
}

/// What the applied commands say, read once per supervisor poll in tick order: the active
/// epoch, deadline misses, rejected commands in a row, skipped ticks, wake-up lateness.
pub(super) struct Health {
    /// Every applied command below this tick has been looked at.
    seen_applied: u64,
    /// The epoch whose command the plant applied last.
    active_epoch: u32,
    misses: u64,
    /// Consecutive rejected commands of the active epoch.
    rejected_run: u64,
    /// Deadline misses since the last applied command: the plant asks and nobody answers.
    unanswered_misses: u64,
    /// Newest tick whose state was published (in lockstep the plant waits for its command).
    newest_state: Option<u64>,
    /// Ticks the plant skipped since the last report: (first, last, count).
    skipped: Option<(u64, u64, u64)>,
    /// Wake-up lateness of every applied tick so far (the progress bar's p99).
    wake: Histogram<u64>,
    /// Realtime: tick 0's absolute time and the tick period, ns.
    schedule: Option<(u64, u64)>,
    hang_timeout_ns: u64,
    hang_timeout_s: f64,
}

impl Health {
    /// From tick 0 at `t0` on; `schedule` only in realtime, `(t0, period_ns)`.
    pub(super) fn new(schedule: Option<(u64, u64)>, hang_timeout_s: f64) -> Self {
        Self {
            seen_applied: 0,
            active_epoch: 1,
            misses: 0,
            rejected_run: 0,
            unanswered_misses: 0,
            newest_state: None,
            skipped: None,
            wake: Histogram::<u64>::new(3).expect("3 significant digits is valid"),
            schedule,
            hang_timeout_ns: (hang_timeout_s * 1e9) as u64,
            hang_timeout_s,
        }
    }

    /// The epoch whose command the plant applied last (epochs need not rise: a scheduled
    /// swap's standby may take over after a newer restart of the controller before it).
    pub(super) fn active_epoch(&self) -> u32 {
        self.active_epoch
    }

    /// Deadline misses over the run so far.
    pub(super) fn misses(&self) -> u64 {
        self.misses
    }

    /// A state received: the plant now asks for its command.
    pub(super) fn state(&mut self, v: &StateSample) {
        if !v.is_final() && !v.is_skipped() {
            self.newest_state = self.newest_state.max(Some(v.k));
        }
    }

    /// Looks at every applied command the recorder has received since the last call.
    pub(super) fn catch_up(&mut self, rec: &Recorder) {
        while self.seen_applied < rec.applied_done() {
            if let Some(a) = rec.applied_at(self.seen_applied) {
                self.applied(&a);
            }
            self.seen_applied += 1;
        }
    }

    fn applied(&mut self, a: &AppliedSample) {
        if let Some((t0, period_ns)) = self.schedule {
            let _ = self
                .wake
                .record(a.t_wake_ns.saturating_sub(t0 + a.k * period_ns));
        }
        match a.status {
            AppliedSample::STATUS_FAILSAFE_DEADLINE_MISS => {
                self.misses += 1;
                self.unanswered_misses += 1;
            }
            AppliedSample::STATUS_FAILSAFE_REJECTED => self.rejected_run += 1,
            AppliedSample::STATUS_APPLIED => {
                self.rejected_run = 0;
                self.unanswered_misses = 0;
                self.active_epoch = a.epoch;
            }
            AppliedSample::STATUS_SKIPPED => {
                let (first, last, n) = self.skipped.get_or_insert((a.k, a.k, 0));
                *first = (*first).min(a.k);
                *last = (*last).max(a.k);
                *n += 1;
            }
            _ => {}
        }
    }

    /// Why the active controller must be replaced at `now`, if it must: hung (no command and
    /// no heartbeat for the hang timeout while the plant asks), or commanding garbage.
    pub(super) fn failing(&self, alive: &Liveness, now: u64) -> Option<String> {
        let silent_ns = alive.controller_silent_ns(self.active_epoch, now);
        // Silent while nobody asks it anything (the plant is stopped, or skips ticks) is
        // not hung: the plant must be waiting for it.
        let asked =
            self.unanswered_misses > 0 || self.newest_state.is_some_and(|k| k >= self.seen_applied);
        // A stopped plant (SIGSTOP) can hold its peers up inside iceoryx2: it must have
        // shown life (ticked, or a heartbeat while it waits) within half the timeout.
        let plant_running = alive.plant_silent_ns(now) < self.hang_timeout_ns / 2;
        if silent_ns > self.hang_timeout_ns && asked && plant_running {
            Some(format!(
                "no command and no heartbeat for {} ms (hung; realtime.hang_timeout {} s)",
                silent_ns / 1_000_000,
                self.hang_timeout_s
            ))
        } else if self.rejected_run >= REJECTED_TICKS_BEFORE_RESTART {
            Some(format!(
                "{} commands in a row rejected (non-finite or out of range)",
                self.rejected_run
            ))
        } else {
            None
        }
    }

    /// The active controller was replaced: its successor starts with a clean record.
    pub(super) fn replaced(&mut self) {
        self.rejected_run = 0;
        self.unanswered_misses = 0;
    }

    /// The ticks skipped since the last call, `(first, last, count)`.
    pub(super) fn take_skipped(&mut self) -> Option<(u64, u64, u64)> {
        self.skipped.take()
    }

    /// The 99th percentile of the wake-up lateness so far, µs (0 without samples).
    pub(super) fn wake_p99_us(&self) -> f64 {
        if self.wake.is_empty() {
            0.0
        } else {
            self.wake.value_at_quantile(0.99) as f64 / 1e3
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn applied(k: u64, status: u32) -> AppliedSample {
        AppliedSample {
            k,
            epoch: 1,
            status,
            ..AppliedSample::default()
        }
    }

    /// Controller epoch 1 last heard of at 0; the plant at `plant_at`.
    fn alive(plant_at: u64) -> Liveness {
        let mut alive = Liveness::default();
        alive.controller(1, 0);
        alive.plant(plant_at);
        alive
    }

    #[test]
    fn a_silent_controller_is_hung_only_while_a_running_plant_asks() {
        let mut h = Health::new(None, 1.0);
        let now = 1500 * MS;
        // Nobody asks: no state waits for its command, no deadline miss.
        assert_eq!(h.failing(&alive(now), now), None);
        h.state(&StateSample {
            k: 0,
            ..StateSample::default()
        });
        assert_eq!(
            h.failing(&alive(now), now).as_deref(),
            Some("no command and no heartbeat for 1500 ms (hung; realtime.hang_timeout 1 s)")
        );
        // A plant silent for half the timeout is stopped, not waiting for the controller.
        assert_eq!(h.failing(&alive(now - 500 * MS), now), None);
        // Within the timeout it is merely late.
        assert_eq!(h.failing(&alive(900 * MS), 900 * MS), None);
    }

    #[test]
    fn rejected_commands_in_a_row_fail_it_and_an_applied_one_clears_the_count() {
        let mut h = Health::new(None, 1.0);
        let alive = alive(0);
        for k in 0..REJECTED_TICKS_BEFORE_RESTART - 1 {
            h.applied(&applied(k, AppliedSample::STATUS_FAILSAFE_REJECTED));
        }
        assert_eq!(h.failing(&alive, 0), None);
        h.applied(&applied(4, AppliedSample::STATUS_APPLIED));
        for k in 5..5 + REJECTED_TICKS_BEFORE_RESTART {
            h.applied(&applied(k, AppliedSample::STATUS_FAILSAFE_REJECTED));
        }
        assert_eq!(
            h.failing(&alive, 0).as_deref(),
            Some("5 commands in a row rejected (non-finite or out of range)")
        );
        h.replaced();
        assert_eq!(h.failing(&alive, 0), None);
    }

    #[test]
    fn skipped_ticks_are_reported_once_as_one_stretch() {
        let mut h = Health::new(None, 1.0);
        for k in [7, 8, 9, 12] {
            h.applied(&applied(k, AppliedSample::STATUS_SKIPPED));
        }
        h.applied(&applied(13, AppliedSample::STATUS_FAILSAFE_DEADLINE_MISS));
        assert_eq!(h.take_skipped(), Some((7, 12, 4)));
        assert_eq!(h.take_skipped(), None);
        assert_eq!(h.misses(), 1);
    }
}
