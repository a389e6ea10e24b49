//! The restart policy for failed loop processes: a rate limit, not a lifetime count.
//!
//! Like systemd's `StartLimitBurst` / `StartLimitIntervalSec`: a process may be restarted
//! at most `max_restarts` times within any sliding `window`; one more failure inside the
//! window ends the run. A long run survives any number of failures that are far enough
//! apart. Each restart waits a back-off that doubles with the failures already in the window
//! (10, 20, 40, 80, 160 ms), so a process that dies at once is not restarted in a hot loop.
//!
//! The policy is pure: time comes in as `now_ns`, so it is tested without sleeping. The
//! supervisor's side (replacing a failed controller, restarting the reference) is below it.

use std::collections::VecDeque;
use std::time::Duration;

use anyhow::Result;
use asv_ipc::monotonic_ns;

use super::processes::{Launch, Origin};
use super::swap_server::Pending;
use super::Supervisor;
use crate::folder::timing_json::RestartRecord;
use crate::live::children::{Exit, Role};

/// First back-off; doubled per recent failure up to [`MAX_BACKOFF_DOUBLINGS`] times.
pub const BASE_BACKOFF: Duration = Duration::from_millis(10);
/// The back-off stops growing after this many doublings (160 ms).
pub const MAX_BACKOFF_DOUBLINGS: u32 = 4;
/// How long a killed controller has to be reaped before its replacement starts: SIGKILL
/// cannot be caught, so this only bounds the wait for the kernel.
const KILLED_GRACE: Duration = Duration::from_millis(500);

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

impl Supervisor<'_> {
    /// Kills (if `kill`) and replaces the controller of `epoch`: bounded retries with
    /// back-off. Returns a failure when the retries are used up.
    pub(super) fn replace_controller(
        &mut self,
        epoch: u32,
        tick: u64,
        reason: &str,
        kill: bool,
    ) -> Result<Option<String>> {
        if kill {
            for c in self
                .guard
                .children
                .iter_mut()
                .filter(|c| c.role == Role::Controller && c.epoch == epoch)
            {
                c.signal(libc::SIGKILL);
                c.stop(KILLED_GRACE);
            }
        }
        self.restarts.push(RestartRecord {
            tick,
            process: "controller".into(),
            reason: reason.to_string(),
        });
        let backoff = match self.policy.controller.on_failure(monotonic_ns()) {
            Ok(b) => b,
            Err(limit) => {
                return Ok(Some(format!(
                    "controller failed at tick {tick} ({reason}); not restarted: {limit}"
                )))
            }
        };
        tracing::warn!(tick, epoch, "controller failed: {reason}; restarting");
        std::thread::sleep(backoff);
        let _ = self.session.cleanup_dead_nodes();
        // The replacement is started exactly as the failed instance was.
        let (kind, launch) = self.launch_of(epoch);
        let new = self.spawn_controller(kind, Origin::Restart, &[], launch)?;
        self.pending = Some(Pending::new(new, None));
        Ok(None)
    }

    /// Replaces the standby of a scheduled swap (`epoch`, taking over at tick `at`) that died
    /// before its tick: a new standby of the same law takes over at the same tick, which the
    /// plant learns before it gets there. Counts against the controller's restart limit.
    pub(super) fn replace_standby(
        &mut self,
        epoch: u32,
        at: u64,
        tick: u64,
        reason: &str,
    ) -> Result<Option<String>> {
        self.restarts.push(RestartRecord {
            tick,
            process: "controller".into(),
            reason: format!("standby {epoch} for tick {at}: {reason}"),
        });
        let backoff = match self.policy.controller.on_failure(monotonic_ns()) {
            Ok(b) => b,
            Err(limit) => {
                return Ok(Some(format!(
                    "the standby for tick {at} failed ({reason}); not restarted: {limit}"
                )))
            }
        };
        tracing::warn!(
            tick,
            epoch,
            "standby for tick {at} failed: {reason}; replacing it"
        );
        std::thread::sleep(backoff);
        let _ = self.session.cleanup_dead_nodes();
        let (kind, launch) = self.launch_of(epoch);
        let new = self.spawn_standby(kind, at, launch)?;
        // The plant switches to the newest switch of a tick: this one, not the dead epoch's.
        self.tx_control
            .send(asv_ipc::samples::ControlSample::activate_epoch(new, at))?;
        Ok(None)
    }

    /// Replaces the remote controller's local fallback (`epoch`), which died in standby.
    /// Counts against the controller's restart limit.
    pub(super) fn replace_fallback(
        &mut self,
        epoch: u32,
        exit: Exit,
        tick: u64,
        active_epoch: u32,
    ) -> Result<Option<String>> {
        self.fallback = None;
        let reason = format!("the remote controller's fallback {epoch} ended with {exit}");
        self.restarts.push(RestartRecord {
            tick,
            process: "controller".into(),
            reason: reason.clone(),
        });
        let backoff = match self.policy.controller.on_failure(monotonic_ns()) {
            Ok(b) => b,
            Err(limit) => return Ok(Some(format!("{reason}; not restarted: {limit}"))),
        };
        tracing::warn!(tick, epoch, "{reason}; replacing it");
        std::thread::sleep(backoff);
        let _ = self.session.cleanup_dead_nodes();
        self.ensure_fallback(active_epoch)?;
        Ok(None)
    }

    /// How `epoch` was started: its law and launch settings (epoch 1's if unknown).
    fn launch_of(&self, epoch: u32) -> (Option<asv_controller::ControllerKind>, Launch) {
        self.epochs
            .iter()
            .find(|e| e.epoch == epoch)
            .map_or((self.opts.controller, Launch::default()), |e| {
                (e.kind, e.launch.clone())
            })
    }

    /// Restarts the reference generator after it ended with `exit`, or the failure when the
    /// restart limit is reached.
    pub(super) fn restart_reference(&mut self, tick: u64, exit: Exit) -> Result<Option<String>> {
        self.restart_helper(Role::Reference, tick, exit)
    }

    /// Restarts the Zenoh bridge after it ended with `exit` (a remote controller loses its
    /// link meanwhile, as if the network failed), or the failure at the restart limit.
    pub(super) fn restart_bridge(&mut self, tick: u64, exit: Exit) -> Result<Option<String>> {
        self.restart_helper(Role::Bridge, tick, exit)
    }

    /// A process that is not a controller (the reference, the bridge), restarted under its
    /// own policy.
    fn restart_helper(&mut self, role: Role, tick: u64, exit: Exit) -> Result<Option<String>> {
        self.restarts.push(RestartRecord {
            tick,
            process: role.name().into(),
            reason: format!("ended with {exit}"),
        });
        let policy = match role {
            Role::Bridge => &mut self.policy.bridge,
            _ => &mut self.policy.reference,
        };
        match policy.on_failure(monotonic_ns()) {
            Ok(backoff) => std::thread::sleep(backoff),
            Err(limit) => {
                return Ok(Some(format!(
                    "{} ended with {exit}; not restarted: {limit}",
                    role.name()
                )))
            }
        }
        tracing::warn!(tick, "{} ended with {exit}; restarting it", role.name());
        let _ = self.session.cleanup_dead_nodes();
        match role {
            Role::Bridge => self.spawn_bridge()?,
            _ => self.spawn_reference()?,
        }
        Ok(None)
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
