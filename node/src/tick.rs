//! The deterministic tick: absolute deadlines `t₀ + k·period` on an injected clock, the pacer
//! and the adaptive wake-up margin (the plant's command gate is [`crate::gate`]).
//!
//! Pure logic over a [`Clock`], so it is tested with [`ManualClock`] without sleeping; the
//! processes use [`MonotonicClock`].

use std::cell::Cell;

/// A monotonic clock in ns that can also sleep until an absolute time.
pub trait Clock {
    /// Now, in ns of the clock's epoch.
    fn now_ns(&self) -> u64;
    /// Returns at or after `t_ns`.
    fn sleep_until_ns(&self, t_ns: u64);
    /// Busy-waits until `t_ns` (for the last few µs before a deadline, where a timer wake-up
    /// would be late).
    fn spin_until_ns(&self, t_ns: u64) {
        while self.now_ns() < t_ns {
            std::hint::spin_loop();
        }
    }
    /// How long the calling thread has been runnable but not running, in total, ns: what
    /// other tasks' turns on the CPU have cost it (see [`crate::spin::SpinGovernor`]). 0 where
    /// unknown.
    fn run_delay_ns(&self) -> u64 {
        0
    }
}

/// `CLOCK_MONOTONIC`, shared by all processes of a run, with absolute-time sleeps (no drift).
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        asv_ipc::monotonic_ns()
    }
    fn sleep_until_ns(&self, t_ns: u64) {
        // An error means SIGINT/SIGTERM arrived; every loop checks for that itself.
        let _ = asv_ipc::sleep_until_ns(t_ns);
    }
    fn run_delay_ns(&self) -> u64 {
        crate::spin::thread_run_delay_ns().unwrap_or(0)
    }
}

/// A clock that only moves when told to: sleeping jumps to the wake-up time, plus an optional
/// injected oversleep (to model a late wake-up) and run delay per spin (to model a host that
/// preempts spinners).
#[derive(Debug, Default)]
pub struct ManualClock {
    now: Cell<u64>,
    oversleep: Cell<u64>,
    spin_run_delay: Cell<u64>,
    run_delay: Cell<u64>,
}

impl ManualClock {
    /// A clock at `t_ns`.
    pub fn at(t_ns: u64) -> Self {
        Self {
            now: Cell::new(t_ns),
            ..Self::default()
        }
    }
    /// Moves time forward by `dt_ns`.
    pub fn advance(&self, dt_ns: u64) {
        self.now.set(self.now.get() + dt_ns);
    }
    /// Makes the next sleeps wake `ns` late.
    pub fn set_oversleep(&self, ns: u64) {
        self.oversleep.set(ns);
    }
    /// Makes every spin that waits (a deadline still ahead) cost `ns` of run delay.
    pub fn set_spin_run_delay(&self, ns: u64) {
        self.spin_run_delay.set(ns);
    }
}

impl Clock for ManualClock {
    fn now_ns(&self) -> u64 {
        self.now.get()
    }
    fn spin_until_ns(&self, t_ns: u64) {
        if t_ns > self.now.get() {
            self.run_delay
                .set(self.run_delay.get() + self.spin_run_delay.get());
        }
        self.now.set(self.now.get().max(t_ns));
    }
    fn run_delay_ns(&self) -> u64 {
        self.run_delay.get()
    }
    fn sleep_until_ns(&self, t_ns: u64) {
        if t_ns > self.now.get() {
            self.now.set(t_ns + self.oversleep.get());
        }
    }
}

/// The tick schedule of a realtime run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TickSchedule {
    /// Absolute start of tick 0 (clock ns).
    pub t0_ns: u64,
    /// Tick period in ns (`dt`).
    pub period_ns: u64,
    /// How long after `t_k` the plant waits for `cmd_k` (ns, < period).
    pub command_budget_ns: u64,
}

impl TickSchedule {
    /// A schedule for `dt` seconds per tick with the command deadline at `fraction` of it.
    pub fn new(t0_ns: u64, dt: f64, fraction: f64) -> Self {
        let period_ns = (dt * 1e9).round() as u64;
        Self {
            t0_ns,
            period_ns,
            command_budget_ns: (period_ns as f64 * fraction).round() as u64,
        }
    }

    /// `t₀ + k·period`: computed from `k`, never accumulated, so there is no drift.
    pub fn tick_start_ns(&self, k: u64) -> u64 {
        self.t0_ns + k * self.period_ns
    }

    /// The absolute time by which `cmd_k` must be in the plant's hands.
    pub fn command_deadline_ns(&self, k: u64) -> u64 {
        self.tick_start_ns(k) + self.command_budget_ns
    }

    /// How late a wake-up at `woke_ns` is for tick `k` (0 if early).
    pub fn lateness_ns(&self, k: u64, woke_ns: u64) -> u64 {
        woke_ns.saturating_sub(self.tick_start_ns(k))
    }
}

/// Smallest early-wake margin: what the spin itself and the clock read need, even on a quiet
/// host.
pub const MIN_WAKE_MARGIN_NS: u64 = 50_000;
/// Largest early-wake margin: past it a late timer costs more CPU in spinning than it saves
/// (2 ms of spin per 10 ms tick is a fifth of a core).
pub const MAX_WAKE_MARGIN_NS: u64 = 2_000_000;
/// Overshoots remembered: the last this many sleeps (20 s of 10 ms ticks), so that one burst
/// of host noise raises the margin for a while and a quiet host brings it back down.
pub const WAKE_WINDOW: usize = 2048;
/// The margin covers all but one overshoot in this many of the window (its 99.9th
/// percentile).
pub const WAKE_QUANTILE_PER: usize = 1000;
/// Overshoots are counted in buckets this wide (the margin's resolution).
pub const WAKE_BUCKET_NS: u64 = 10_000;
/// Added to the quantile: the spin must start before `t_k`, not at it.
pub const WAKE_GUARD_NS: u64 = 20_000;
/// Until this many overshoots are known the margin is at least the initial one.
pub const WAKE_WARM_UP: usize = 32;
/// Buckets of overshoot up to the largest margin; one more holds everything beyond.
const WAKE_BUCKETS: usize = (MAX_WAKE_MARGIN_NS / WAKE_BUCKET_NS) as usize;

/// The early-wake margin, learnt online from how late this host's timer wakes a sleeper
/// (`woke − asked`): a high quantile of the last [`WAKE_WINDOW`] overshoots plus a guard,
/// between [`MIN_WAKE_MARGIN_NS`] and [`MAX_WAKE_MARGIN_NS`]. Fixed-size: nothing allocates
/// per tick; each update is one bucket in, one out and a scan of the buckets.
#[derive(Debug, Clone)]
pub struct WakeMargin {
    /// Bucket of each remembered overshoot, oldest overwritten first.
    ring: [u8; WAKE_WINDOW],
    next: usize,
    len: usize,
    counts: [u16; WAKE_BUCKETS + 1],
    initial_ns: u64,
    margin_ns: u64,
    adaptive: bool,
}

impl WakeMargin {
    /// A margin that starts at `initial_ns` and then follows the measured overshoot.
    pub fn adaptive(initial_ns: u64) -> Self {
        let initial_ns = initial_ns.clamp(MIN_WAKE_MARGIN_NS, MAX_WAKE_MARGIN_NS);
        Self {
            ring: [0; WAKE_WINDOW],
            next: 0,
            len: 0,
            counts: [0; WAKE_BUCKETS + 1],
            initial_ns,
            margin_ns: initial_ns,
            adaptive: true,
        }
    }

    /// A margin that stays `ns` whatever the timer does (0: sleep right up to the tick); the
    /// overshoot is still measured.
    pub fn fixed(ns: u64) -> Self {
        Self {
            adaptive: false,
            margin_ns: ns,
            initial_ns: ns,
            ..Self::adaptive(0)
        }
    }

    /// How long before the deadline to stop sleeping and start spinning, ns.
    pub fn margin_ns(&self) -> u64 {
        self.margin_ns
    }

    /// Overshoots measured so far (at most the window).
    pub fn samples(&self) -> usize {
        self.len
    }

    /// The window's high quantile of the overshoot, rounded up to its bucket, ns (0 before
    /// any sample; beyond [`MAX_WAKE_MARGIN_NS`] reads as one bucket more).
    pub fn quantile_ns(&self) -> u64 {
        let allowed_above = self.len / WAKE_QUANTILE_PER;
        let mut above = 0usize;
        for (b, &n) in self.counts.iter().enumerate().rev() {
            above += usize::from(n);
            if above > allowed_above {
                return (b as u64 + 1) * WAKE_BUCKET_NS;
            }
        }
        0
    }

    /// One sleep woke `overshoot_ns` after it asked to.
    pub fn record(&mut self, overshoot_ns: u64) {
        let bucket = (overshoot_ns / WAKE_BUCKET_NS).min(WAKE_BUCKETS as u64) as u8;
        if self.len == WAKE_WINDOW {
            let old = self.ring[self.next];
            self.counts[usize::from(old)] -= 1;
        } else {
            self.len += 1;
        }
        self.ring[self.next] = bucket;
        self.counts[usize::from(bucket)] += 1;
        self.next = (self.next + 1) % WAKE_WINDOW;
        if self.adaptive {
            let mut m = self.quantile_ns() + WAKE_GUARD_NS;
            if self.len < WAKE_WARM_UP {
                m = m.max(self.initial_ns);
            }
            self.margin_ns = m.clamp(MIN_WAKE_MARGIN_NS, MAX_WAKE_MARGIN_NS);
        }
    }
}

// The ring's buckets must fit its `u8`s and the counts their `u16`s.
const _: () = assert!(WAKE_BUCKETS < u8::MAX as usize && WAKE_WINDOW < u16::MAX as usize);

/// Waits for each tick's absolute start on a clock; a late tick runs at once and the next one
/// keeps its own deadline (no drift, no skipped ticks).
///
/// It sleeps until `t_k − margin` and busy-waits the rest, so a timer that wakes up to
/// `margin` late still starts the tick on time (hybrid sleep/spin); the margin is a
/// [`WakeMargin`], learnt from the overshoot of every sleep.
#[derive(Debug)]
pub struct Pacer<'c, C: Clock> {
    clock: &'c C,
    schedule: TickSchedule,
    margin: WakeMargin,
}

impl<'c, C: Clock> Pacer<'c, C> {
    /// A pacer over `clock` that sleeps right up to each tick.
    pub fn new(clock: &'c C, schedule: TickSchedule) -> Self {
        Self::with_margin(clock, schedule, WakeMargin::fixed(0))
    }

    /// A pacer that wakes `margin` before each tick and spins to its start.
    pub fn with_margin(clock: &'c C, schedule: TickSchedule, margin: WakeMargin) -> Self {
        Self {
            clock,
            schedule,
            margin,
        }
    }

    /// The schedule.
    pub fn schedule(&self) -> &TickSchedule {
        &self.schedule
    }

    /// The early-wake margin and what it has measured.
    pub fn margin(&self) -> &WakeMargin {
        &self.margin
    }

    /// Sleeps until tick `k` starts; returns the wake-up time.
    pub fn wait_for_tick(&mut self, k: u64) -> u64 {
        self.wait_for_tick_as(k, true)
    }

    /// Like [`Pacer::wait_for_tick`]; `spin == false` sleeps right up to the tick instead of
    /// waking the margin early (the overshoot is measured all the same).
    pub fn wait_for_tick_as(&mut self, k: u64, spin: bool) -> u64 {
        let start = self.schedule.tick_start_ns(k);
        if spin {
            sleep_then_spin(self.clock, &mut self.margin, start);
        } else if self.clock.now_ns() < start {
            self.clock.sleep_until_ns(start);
            self.margin
                .record(self.clock.now_ns().saturating_sub(start));
        }
        self.clock.now_ns()
    }
}

/// Sleeps until `margin` before `t_ns`, measuring the sleep's overshoot into `margin` (only a
/// sleep that happened: a deadline already passed says nothing about the timer), then spins
/// to `t_ns`.
pub fn sleep_then_spin<C: Clock>(clock: &C, margin: &mut WakeMargin, t_ns: u64) {
    sleep_before(clock, margin, t_ns);
    clock.spin_until_ns(t_ns);
}

/// Sleeps until `margin` before `t_ns` and measures the overshoot, without the spin (the
/// controller polls its port instead).
pub fn sleep_before<C: Clock>(clock: &C, margin: &mut WakeMargin, t_ns: u64) {
    let asked = t_ns.saturating_sub(margin.margin_ns());
    if clock.now_ns() < asked {
        clock.sleep_until_ns(asked);
        margin.record(clock.now_ns().saturating_sub(asked));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_has_no_drift_even_after_late_wakeups() {
        let clock = ManualClock::at(1_000);
        let mut pacer = Pacer::new(&clock, TickSchedule::new(1_000_000, 0.01, 0.8));
        let s = *pacer.schedule();
        assert_eq!(s.period_ns, 10_000_000);
        assert_eq!(s.command_budget_ns, 8_000_000);
        let woke = pacer.wait_for_tick(0);
        assert_eq!(woke, 1_000_000);
        // Tick 1 wakes 3 ms late; tick 2 keeps its absolute deadline t0 + 2·period.
        clock.set_oversleep(3_000_000);
        let woke = pacer.wait_for_tick(1);
        assert_eq!(s.lateness_ns(1, woke), 3_000_000);
        clock.set_oversleep(0);
        let woke = pacer.wait_for_tick(2);
        assert_eq!(woke, 1_000_000 + 2 * 10_000_000);
        assert_eq!(s.lateness_ns(2, woke), 0);
        // Far behind (a whole period late): the tick runs at once, none is skipped.
        clock.advance(25_000_000);
        let woke = pacer.wait_for_tick(3);
        assert_eq!(woke, clock.now_ns());
        assert_eq!(s.lateness_ns(3, woke), woke - s.tick_start_ns(3));
        assert_eq!(
            s.tick_start_ns(1_000_000),
            1_000_000 + 1_000_000 * 10_000_000
        );
    }

    #[test]
    fn early_wake_absorbs_timer_lateness() {
        let clock = ManualClock::at(0);
        let s = TickSchedule::new(1_000_000, 0.01, 0.8);
        let mut pacer = Pacer::with_margin(&clock, s, WakeMargin::fixed(300_000));
        // The timer wakes 200 µs late, inside the 300 µs margin: the tick starts on time.
        clock.set_oversleep(200_000);
        assert_eq!(s.lateness_ns(0, pacer.wait_for_tick(0)), 0);
        // 500 µs late overshoots the margin by 200 µs: that is the lateness.
        clock.set_oversleep(500_000);
        assert_eq!(s.lateness_ns(1, pacer.wait_for_tick(1)), 200_000);
    }

    /// Runs ticks `ks` with every sleep waking `oversleep` late; the lateness of each.
    fn run_ticks(
        clock: &ManualClock,
        pacer: &mut Pacer<'_, ManualClock>,
        ks: std::ops::Range<u64>,
        oversleep: u64,
    ) -> Vec<u64> {
        clock.set_oversleep(oversleep);
        let s = *pacer.schedule();
        ks.map(|k| s.lateness_ns(k, pacer.wait_for_tick(k)))
            .collect()
    }

    #[test]
    fn adaptive_margin_grows_after_late_wakeups_up_to_its_bound() {
        let clock = ManualClock::at(0);
        let s = TickSchedule::new(1_000_000, 0.01, 0.8);
        let mut pacer = Pacer::with_margin(&clock, s, WakeMargin::adaptive(200_000));
        assert_eq!(pacer.margin().margin_ns(), 200_000);
        // A quiet timer: inside the initial margin every tick starts at t_k exactly.
        let late = run_ticks(&clock, &mut pacer, 0..40, 30_000);
        assert!(late.iter().all(|l| *l == 0), "{late:?}");
        // …and once warmed up the margin shrinks to the overshoot's bucket plus the guard.
        assert_eq!(pacer.margin().quantile_ns(), 40_000);
        assert_eq!(pacer.margin().margin_ns(), 40_000 + WAKE_GUARD_NS);
        // The host turns noisy: 700 µs late. The first such tick is late by what the margin
        // lacked; it lifts the margin over the next ones at once (under 1000 samples the
        // 99.9th percentile is the largest).
        let late = run_ticks(&clock, &mut pacer, 40..43, 700_000);
        assert_eq!(late[0], 700_000 - 60_000);
        assert_eq!(pacer.margin().margin_ns(), 710_000 + WAKE_GUARD_NS);
        let late = run_ticks(&clock, &mut pacer, 43..60, 700_000);
        assert!(late.iter().all(|l| *l == 0), "{late:?}");
        // Far beyond the bound: the margin stops at it, and the rest is lateness.
        let late = run_ticks(&clock, &mut pacer, 60..70, 5_000_000);
        assert_eq!(pacer.margin().margin_ns(), MAX_WAKE_MARGIN_NS);
        assert_eq!(late[9], 5_000_000 - MAX_WAKE_MARGIN_NS);
    }

    #[test]
    fn adaptive_margin_decays_when_the_host_is_quiet_down_to_its_bound() {
        let clock = ManualClock::at(0);
        let s = TickSchedule::new(1_000_000, 0.01, 0.8);
        let mut pacer = Pacer::with_margin(&clock, s, WakeMargin::adaptive(200_000));
        run_ticks(&clock, &mut pacer, 0..100, 1_500_000);
        assert_eq!(pacer.margin().margin_ns(), 1_510_000 + WAKE_GUARD_NS);
        // A perfect timer from here on: the noisy overshoots leave the window one by one, and
        // with all of them gone the margin is the smallest there is.
        let n = WAKE_WINDOW as u64;
        run_ticks(&clock, &mut pacer, 100..100 + n - 10, 0);
        assert!(
            pacer.margin().margin_ns() > 1_000_000,
            "a few are still remembered"
        );
        let late = run_ticks(&clock, &mut pacer, 100 + n - 10..100 + n, 0);
        assert!(late.iter().all(|l| *l == 0), "{late:?}");
        assert_eq!(pacer.margin().samples(), WAKE_WINDOW);
        assert_eq!(pacer.margin().quantile_ns(), WAKE_BUCKET_NS);
        assert_eq!(pacer.margin().margin_ns(), MIN_WAKE_MARGIN_NS);
    }

    #[test]
    fn a_fixed_margin_measures_but_never_moves_and_a_missed_sleep_is_not_measured() {
        let mut m = WakeMargin::fixed(0);
        m.record(900_000);
        assert_eq!((m.margin_ns(), m.quantile_ns()), (0, 910_000));
        let clock = ManualClock::at(0);
        let s = TickSchedule::new(1_000_000, 0.01, 0.8);
        let mut pacer = Pacer::with_margin(&clock, s, WakeMargin::adaptive(200_000));
        // Already past tick 0 (the process was stopped): no sleep, nothing learnt.
        clock.advance(5_000_000);
        pacer.wait_for_tick(0);
        assert_eq!(pacer.margin().samples(), 0);
    }
}
