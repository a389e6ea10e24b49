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

use std::time::Duration;

use anyhow::Result;
use asv_ipc::monotonic_ns;

use super::epochs::{Launch, Origin};
use super::pending::Pending;
use super::supervisor::Supervisor;
use crate::live::children::{Exit, Role};
use asv_run_folder::timing_json::RestartRecord;

/// How long a killed controller has to be reaped before its replacement starts: SIGKILL
/// cannot be caught, so this only bounds the wait for the kernel.
const KILLED_GRACE: Duration = Duration::from_millis(500);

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
