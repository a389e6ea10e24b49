//! The vessel's checks on what comes from the shore: a command or ready sample is
//! published into the loop only after [`Guard`] found nothing wrong with it.

use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use asv_ipc::samples::{CommandSample, ReadySample};

use crate::wire::{self, Refusal};

/// Inbound samples one key may carry per [`FLOOD_WINDOW`] (the token bucket's depth).
pub const FLOOD_BURST: f64 = 8.0;
/// The loop's tick: the bucket refills [`FLOOD_BURST`] tokens per window.
pub const FLOOD_WINDOW: Duration = Duration::from_millis(10);
/// A command may be this many ticks older than the newest state forwarded.
pub const STALE_TICKS: u64 = 2;
/// Epochs announced by ready samples that are remembered (newest win).
const ANNOUNCED: usize = 16;

/// A token bucket: at most [`FLOOD_BURST`] samples in any [`FLOOD_WINDOW`] on average.
#[derive(Debug, Clone, Copy)]
pub struct TokenBucket {
    tokens: f64,
    last: Instant,
}

impl TokenBucket {
    /// A full bucket.
    pub fn new(now: Instant) -> Self {
        Self {
            tokens: FLOOD_BURST,
            last: now,
        }
    }

    /// Takes a token for a sample that arrived at `at`; false when none is left.
    pub fn take(&mut self, at: Instant) -> bool {
        let dt = at.saturating_duration_since(self.last).as_secs_f64();
        self.last = self.last.max(at);
        self.tokens =
            (self.tokens + dt * FLOOD_BURST / FLOOD_WINDOW.as_secs_f64()).min(FLOOD_BURST);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

/// What the vessel's iceoryx2 → zenoh thread tells the checks, without a lock.
#[derive(Debug)]
pub struct LoopView {
    /// Tick of the newest state forwarded ([`u64::MAX`]: none yet).
    newest_state: AtomicU64,
    /// The active epoch that state named.
    active_epoch: AtomicU32,
}

impl Default for LoopView {
    fn default() -> Self {
        Self {
            newest_state: AtomicU64::new(u64::MAX),
            active_epoch: AtomicU32::new(0),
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
}

/// Validates inbound commands and ready samples (see [`Refusal`] for every check).
#[derive(Debug)]
pub struct Guard<'a> {
    tag: u64,
    view: &'a LoopView,
    announced: [u32; ANNOUNCED],
    next_slot: usize,
    command_bucket: TokenBucket,
    ready_bucket: TokenBucket,
}

impl<'a> Guard<'a> {
    /// Checks for run `tag`, reading the loop's progress from `view`.
    pub fn new(tag: u64, view: &'a LoopView, now: Instant) -> Self {
        Self {
            tag,
            view,
            announced: [0; ANNOUNCED],
            next_slot: 0,
            command_bucket: TokenBucket::new(now),
            ready_bucket: TokenBucket::new(now),
        }
    }

    /// The command in `bytes`, which arrived at `at`, if it may reach the plant.
    pub fn command(&mut self, at: Instant, bytes: &[u8]) -> Result<CommandSample, Refusal> {
        if !self.command_bucket.take(at) {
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
        let active = self.view.active_epoch.load(Ordering::Relaxed);
        if c.epoch != active && !self.announced.contains(&c.epoch) {
            return Err(Refusal::Epoch { epoch: c.epoch });
        }
        Ok(c)
    }

    /// The ready sample in `bytes`, if it is a controller's; its epoch is then announced.
    pub fn ready(&mut self, at: Instant, bytes: &[u8]) -> Result<ReadySample, Refusal> {
        if !self.ready_bucket.take(at) {
            return Err(Refusal::Flood);
        }
        let r: ReadySample = wire::decode(self.tag, bytes)?;
        if r.process != ReadySample::CONTROLLER || r.epoch == 0 {
            return Err(Refusal::Forged);
        }
        if !self.announced.contains(&r.epoch) {
            self.announced[self.next_slot] = r.epoch;
            self.next_slot = (self.next_slot + 1) % ANNOUNCED;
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
        // No state yet: epoch 1 is not active and not announced.
        assert_eq!(
            g.command(next(), &encode(TAG, &command(0, 1))),
            Err(Refusal::Epoch { epoch: 1 })
        );
        view.saw_state(10, 1);
        assert!(g.command(next(), &encode(TAG, &command(10, 1))).is_ok());
        assert!(g.command(next(), &encode(TAG, &command(8, 1))).is_ok());
        assert_eq!(
            g.command(next(), &encode(TAG, &command(7, 1))),
            Err(Refusal::Stale { k: 7, newest: 10 })
        );
        assert_eq!(
            g.command(next(), &encode(TAG, &command(10, 0))),
            Err(Refusal::Forged)
        );
        let mut nan = command(10, 1);
        nan.tau[0] = f64::NAN;
        assert_eq!(
            g.command(next(), &encode(TAG, &nan)),
            Err(Refusal::NonFinite)
        );
        assert_eq!(
            g.command(next(), &encode(TAG, &command(10, 2))),
            Err(Refusal::Epoch { epoch: 2 })
        );
        // A controller of epoch 2 says ready: its commands pass.
        assert!(g.ready(next(), &ready(ReadySample::CONTROLLER, 2)).is_ok());
        assert!(g.command(next(), &encode(TAG, &command(10, 2))).is_ok());
        assert!(matches!(
            g.command(next(), &[0u8; 3]),
            Err(Refusal::Size { .. })
        ));
    }

    #[test]
    fn forged_readies_are_refused() {
        let view = LoopView::default();
        let t0 = Instant::now();
        let mut g = Guard::new(TAG, &view, t0);
        let later = t0 + FLOOD_WINDOW;
        assert_eq!(
            g.ready(later, &ready(ReadySample::PLANT, 1)),
            Err(Refusal::Forged)
        );
        assert_eq!(
            g.ready(later, &ready(ReadySample::CONTROLLER, 0)),
            Err(Refusal::Forged)
        );
        assert_eq!(
            g.ready(later, &ready(ReadySample::CONTROLLER, 0)),
            Err(Refusal::Forged)
        );
        // Forged epochs were not announced.
        view.saw_state(0, 5);
        assert_eq!(
            g.command(later, &encode(TAG, &command(0, 1))),
            Err(Refusal::Epoch { epoch: 1 })
        );
    }

    #[test]
    fn a_burst_beyond_eight_per_window_is_a_flood() {
        let t0 = Instant::now();
        let mut b = TokenBucket::new(t0);
        let passed = (0..1000).filter(|_| b.take(t0)).count();
        assert_eq!(passed, 8);
        // One tick later, eight more; a steady 100 Hz never floods.
        assert!((0..8).all(|_| b.take(t0 + FLOOD_WINDOW)));
        assert!(!b.take(t0 + FLOOD_WINDOW));
        let mut steady = TokenBucket::new(t0);
        assert!((1..10_000u32).all(|i| steady.take(t0 + FLOOD_WINDOW * i)));
    }
}
