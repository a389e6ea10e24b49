//! The vessel's checks on what comes from the shore: a command or ready sample is
//! published into the loop only after [`Guard`] found nothing wrong with it.

use std::sync::atomic::{AtomicU32, AtomicU64, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use asv_ipc::samples::{CommandSample, ReadySample};

use crate::wire::{self, Refusal};

/// Inbound samples one key may carry per [`FLOOD_WINDOW`] (the token bucket's depth).
pub const FLOOD_BURST: f64 = 8.0;
/// The loop's tick: the bucket refills [`FLOOD_BURST`] tokens per window.
pub const FLOOD_WINDOW: Duration = Duration::from_millis(10);
/// A command may be this many ticks older than the newest state forwarded.
pub const STALE_TICKS: u64 = 2;
/// Granted epochs remembered (newest win): more than a run's remote controllers shadow at
/// once.
pub const GRANTED: usize = 16;

/// A token bucket: at most [`FLOOD_BURST`] samples in any [`FLOOD_WINDOW`] on average, or
/// per tick of the plant where the plant runs faster (lockstep: a tick per round trip).
#[derive(Debug, Clone, Copy)]
pub struct TokenBucket {
    tokens: f64,
    last: Instant,
    /// The newest state when the bucket was last refilled for one.
    state: Option<u64>,
}

impl TokenBucket {
    /// A full bucket.
    pub fn new(now: Instant) -> Self {
        Self {
            tokens: FLOOD_BURST,
            last: now,
            state: None,
        }
    }

    /// Takes a token for a sample that arrived at `at`, with `state` the newest state
    /// forwarded; false when none is left. A new state refills the bucket.
    pub fn take(&mut self, at: Instant, state: Option<u64>) -> bool {
        let dt = at.saturating_duration_since(self.last).as_secs_f64();
        self.last = self.last.max(at);
        self.tokens =
            (self.tokens + dt * FLOOD_BURST / FLOOD_WINDOW.as_secs_f64()).min(FLOOD_BURST);
        if state.is_some() && state != self.state {
            self.state = state;
            self.tokens = FLOOD_BURST;
        }
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

/// What the forwarding threads tell each other, without a lock: the loop's progress (from
/// the states forwarded) and the epochs the supervisor granted to remote controllers
/// (from the join replies that crossed this bridge).
#[derive(Debug)]
pub struct LoopView {
    /// Tick of the newest state forwarded ([`u64::MAX`]: none yet).
    newest_state: AtomicU64,
    /// The active epoch that state named.
    active_epoch: AtomicU32,
    /// Granted epochs, newest [`GRANTED`] (0: empty slot).
    granted: [AtomicU32; GRANTED],
    next_grant: AtomicUsize,
}

impl Default for LoopView {
    fn default() -> Self {
        Self {
            newest_state: AtomicU64::new(u64::MAX),
            active_epoch: AtomicU32::new(0),
            granted: std::array::from_fn(|_| AtomicU32::new(0)),
            next_grant: AtomicUsize::new(0),
        }
    }
}

impl LoopView {
    /// Records a state just forwarded.
    pub fn saw_state(&self, k: u64, active_epoch: u32) {
        self.newest_state.store(k, Ordering::Relaxed);
        self.active_epoch.store(active_epoch, Ordering::Relaxed);
    }

    fn newest_state(&self) -> Option<u64> {
        Some(self.newest_state.load(Ordering::Relaxed)).filter(|k| *k != u64::MAX)
    }

    /// The supervisor granted `epoch` to a remote controller (a join's reply). Stored
    /// before the reply is passed on, so the controller's first sample finds it.
    pub fn grant(&self, epoch: u32) {
        if epoch == 0 || self.is_granted(epoch) {
            return;
        }
        let slot = self.next_grant.fetch_add(1, Ordering::AcqRel) % GRANTED;
        self.granted[slot].store(epoch, Ordering::Release);
    }

    /// Whether `epoch` is a remote controller's.
    pub fn is_granted(&self, epoch: u32) -> bool {
        epoch != 0
            && self
                .granted
                .iter()
                .any(|g| g.load(Ordering::Acquire) == epoch)
    }
}

/// Validates inbound commands and ready samples (see [`Refusal`] for every check). Only
/// epochs granted to remote controllers may come from the network: a peer can never
/// command as the vessel's own controller (two writers of one epoch).
#[derive(Debug)]
pub struct Guard<'a> {
    tag: u64,
    view: &'a LoopView,
    command_bucket: TokenBucket,
    ready_bucket: TokenBucket,
}

impl<'a> Guard<'a> {
    /// Checks for run `tag`, reading the loop's progress from `view`.
    pub fn new(tag: u64, view: &'a LoopView, now: Instant) -> Self {
        Self {
            tag,
            view,
            command_bucket: TokenBucket::new(now),
            ready_bucket: TokenBucket::new(now),
        }
    }

    /// The command in `bytes`, which arrived at `at`, if it may reach the plant.
    pub fn command(&mut self, at: Instant, bytes: &[u8]) -> Result<CommandSample, Refusal> {
        if !self.command_bucket.take(at, self.view.newest_state()) {
            return Err(Refusal::Flood);
        }
        let c: CommandSample = wire::decode(self.tag, bytes)?;
        if c.epoch == 0 {
            return Err(Refusal::Forged);
        }
        if !wire::command_is_finite(&c) {
            return Err(Refusal::NonFinite);
        }
        if let Some(newest) = self.view.newest_state() {
            if c.k.saturating_add(STALE_TICKS) < newest {
                return Err(Refusal::Stale { k: c.k, newest });
            }
        }
        if !self.view.is_granted(c.epoch) {
            return Err(Refusal::Epoch { epoch: c.epoch });
        }
        Ok(c)
    }

    /// The ready sample (or heartbeat) in `bytes`, if it is a remote controller's.
    pub fn ready(&mut self, at: Instant, bytes: &[u8]) -> Result<ReadySample, Refusal> {
        if !self.ready_bucket.take(at, self.view.newest_state()) {
            return Err(Refusal::Flood);
        }
        let r: ReadySample = wire::decode(self.tag, bytes)?;
        if r.process != ReadySample::CONTROLLER || r.epoch == 0 {
            return Err(Refusal::Forged);
        }
        if !self.view.is_granted(r.epoch) {
            return Err(Refusal::Epoch { epoch: r.epoch });
        }
        Ok(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::encode;

    const TAG: u64 = 7;

    fn command(k: u64, epoch: u32) -> CommandSample {
        CommandSample {
            k,
            epoch,
            ..Default::default()
        }
    }

    fn ready(process: u32, epoch: u32) -> Vec<u8> {
        encode(
            TAG,
            &ReadySample {
                process,
                epoch,
                ..Default::default()
            },
        )
    }

    #[test]
    fn commands_are_checked_for_epoch_staleness_and_values() {
        let view = LoopView::default();
        let t0 = Instant::now();
        let mut g = Guard::new(TAG, &view, t0);
        let mut at = t0;
        let mut next = || {
            at += FLOOD_WINDOW;
            at
        };
        view.saw_state(10, 1);
        // The vessel's own epoch 1 is active, but was never granted: no peer commands as it.
        assert_eq!(
            g.command(next(), &encode(TAG, &command(10, 1))),
            Err(Refusal::Epoch { epoch: 1 })
        );
        assert_eq!(
            g.ready(next(), &ready(ReadySample::CONTROLLER, 2)),
            Err(Refusal::Epoch { epoch: 2 }),
            "a ready sample announces nothing by itself"
        );
        view.grant(2);
        assert!(g.ready(next(), &ready(ReadySample::CONTROLLER, 2)).is_ok());
        assert!(g.command(next(), &encode(TAG, &command(10, 2))).is_ok());
        assert!(g.command(next(), &encode(TAG, &command(8, 2))).is_ok());
        assert_eq!(
            g.command(next(), &encode(TAG, &command(7, 2))),
            Err(Refusal::Stale { k: 7, newest: 10 })
        );
        assert_eq!(
            g.command(next(), &encode(TAG, &command(10, 0))),
            Err(Refusal::Forged)
        );
        let mut nan = command(10, 2);
        nan.tau[0] = f64::NAN;
        assert_eq!(
            g.command(next(), &encode(TAG, &nan)),
            Err(Refusal::NonFinite)
        );
        assert!(matches!(
            g.command(next(), &[0u8; 3]),
            Err(Refusal::Size { .. })
        ));
    }

    #[test]
    fn forged_readies_are_refused_and_grants_are_bounded() {
        let view = LoopView::default();
        let t0 = Instant::now();
        let mut g = Guard::new(TAG, &view, t0);
        let later = t0 + FLOOD_WINDOW;
        view.grant(1);
        assert_eq!(
            g.ready(later, &ready(ReadySample::PLANT, 1)),
            Err(Refusal::Forged)
        );
        assert_eq!(
            g.ready(later, &ready(ReadySample::CONTROLLER, 0)),
            Err(Refusal::Forged)
        );
        view.grant(0);
        assert!(!view.is_granted(0));
        for e in 2..=(GRANTED as u32 + 1) {
            view.grant(e);
        }
        assert!(!view.is_granted(1), "the oldest grant made room");
        assert!(view.is_granted(GRANTED as u32 + 1));
        view.grant(5);
        assert!(view.is_granted(2), "a grant held already takes no slot");
    }

    #[test]
    fn a_burst_beyond_eight_per_window_or_tick_is_a_flood() {
        let t0 = Instant::now();
        let mut b = TokenBucket::new(t0);
        let passed = (0..1000).filter(|_| b.take(t0, None)).count();
        assert_eq!(passed, 8);
        // One tick later, eight more; a steady 100 Hz never floods.
        assert!((0..8).all(|_| b.take(t0 + FLOOD_WINDOW, None)));
        assert!(!b.take(t0 + FLOOD_WINDOW, None));
        let mut steady = TokenBucket::new(t0);
        assert!((1..10_000u32).all(|i| steady.take(t0 + FLOOD_WINDOW * i, None)));
        // Lockstep: a tick per round trip, far faster than 100 Hz, one command a tick.
        let mut fast = TokenBucket::new(t0);
        assert!((0..10_000u64).all(|k| fast.take(t0, Some(k))));
        assert_eq!((0..1000).filter(|_| fast.take(t0, Some(9_999))).count(), 7);
    }
}
