//! The restart policy: a rate limit (systemd's `StartLimitBurst` in `StartLimitIntervalSec`)
//! and a backoff, pure over the times of the failures.

use std::collections::VecDeque;
use std::time::Duration;

/// First back-off; doubled per recent failure up to [`MAX_BACKOFF_DOUBLINGS`] times.
pub const BASE_BACKOFF: Duration = Duration::from_millis(10);

/// The back-off stops growing after this many doublings (160 ms).
pub const MAX_BACKOFF_DOUBLINGS: u32 = 4;

/// The restart limit was reached: `restarts` restarts within `window` already.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("restarted {restarts} times within {window:?} already (realtime.max_restarts, realtime.restart_window)")]
pub struct LimitReached {
    /// Restarts inside the window.
    pub restarts: usize,
    /// The window.
    pub window: Duration,
}

/// The restart history of one process role.
#[derive(Debug, Clone)]
pub struct RestartPolicy {
    max_restarts: usize,
    window_ns: u64,
    /// Times of the restarts still inside the window (at most `max_restarts`).
    recent: VecDeque<u64>,
    total: usize,
}

impl RestartPolicy {
    /// At most `max_restarts` restarts within `window`.
    pub fn new(max_restarts: u32, window: Duration) -> Self {
        Self {
            max_restarts: max_restarts as usize,
            window_ns: window.as_nanos().min(u128::from(u64::MAX)) as u64,
            recent: VecDeque::with_capacity(max_restarts as usize),
            total: 0,
        }
    }

    /// A failure at `now_ns`: the back-off to wait before restarting, or the limit.
    pub fn on_failure(&mut self, now_ns: u64) -> Result<Duration, LimitReached> {
        while self
            .recent
            .front()
            .is_some_and(|t| now_ns.saturating_sub(*t) >= self.window_ns)
        {
            self.recent.pop_front();
        }
        if self.recent.len() >= self.max_restarts {
            return Err(LimitReached {
                restarts: self.recent.len(),
                window: Duration::from_nanos(self.window_ns),
            });
        }
        let doublings = (self.recent.len() as u32).min(MAX_BACKOFF_DOUBLINGS);
        self.recent.push_back(now_ns);
        self.total += 1;
        Ok(BASE_BACKOFF * (1 << doublings))
    }

    /// Restarts granted over the whole run.
    pub fn total(&self) -> usize {
        self.total
    }
}

/// One policy per restartable role, by name.
#[derive(Debug, Clone)]
pub struct Restarts {
    /// Controller instances.
    pub controller: RestartPolicy,
    /// The reference generator.
    pub reference: RestartPolicy,
    /// The Zenoh bridge of `asv run --remote`.
    pub bridge: RestartPolicy,
}

impl Restarts {
    /// The same limit for every role.
    pub fn new(max_restarts: u32, window: Duration) -> Self {
        Self {
            controller: RestartPolicy::new(max_restarts, window),
            reference: RestartPolicy::new(max_restarts, window),
            bridge: RestartPolicy::new(max_restarts, window),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn failures_far_apart_never_reach_the_limit() {
        let mut p = RestartPolicy::new(5, Duration::from_secs(60));
        // A failure every 13 s for an hour: at most 5 in any 60 s window.
        for i in 0..277u64 {
            assert!(p.on_failure(i * 13 * S).is_ok(), "failure {i}");
        }
        assert_eq!(p.total(), 277);
    }

    #[test]
    fn a_burst_beyond_the_limit_ends_it() {
        let mut p = RestartPolicy::new(3, Duration::from_secs(10));
        let backoffs: Vec<_> = (0..3)
            .map(|i| p.on_failure(i * S).expect("within limit"))
            .collect();
        assert_eq!(
            backoffs,
            [10, 20, 40].map(Duration::from_millis).to_vec(),
            "back-off doubles"
        );
        let e = p.on_failure(3 * S).expect_err("fourth within 10 s");
        assert_eq!(e.restarts, 3);
        assert!(e.to_string().contains("realtime.max_restarts"), "{e}");
        // Once the first has left the window, one more is allowed.
        assert!(p.on_failure(10 * S).is_ok());
    }

    #[test]
    fn zero_restarts_means_the_first_failure_ends_the_run() {
        let mut p = RestartPolicy::new(0, Duration::from_secs(1));
        assert!(p.on_failure(0).is_err());
        assert_eq!(p.total(), 0);
    }

    #[test]
    fn back_off_is_capped() {
        let mut p = RestartPolicy::new(10, Duration::from_secs(3600));
        let last = (0..10).map(|i| p.on_failure(i).expect("ok")).last();
        assert_eq!(last, Some(Duration::from_millis(160)));
    }
}
