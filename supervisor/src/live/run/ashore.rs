//! Controllers on another host (`asv join`, docs/remote.md): the epochs the supervisor
//! grants them, the hand-over to one (`asv swap --remote NAME`), the local fallback that
//! shadows a remote controller in command, and the failover to it when the link goes quiet.
//!
//! A remote controller is no child of this supervisor: it is known by its epoch only. It
//! joins (a [`SwapRequest::JOIN`] through the bridge), is granted an epoch, says ready and
//! shadows the loop like any standby; the plant's epoch fence keeps its commands unused
//! until this supervisor activates that epoch.

use asv_run_folder::timing_json::FailoverRecord;

use anyhow::Result;
use asv_controller::ControllerKind;
use asv_ipc::monotonic_ns;
use asv_ipc::samples::{ReadySample, SwapRequest, SWAP_TEXT_LEN};

use super::epochs::{Epoch, Launch, Origin};
use super::joins::{Joined, MAX_JOINS};
use super::pending::Pending;
use super::supervisor::Supervisor;

/// The name in a JOIN or REMOTE request (the `bin` field), checked.
fn requested_name(r: &SwapRequest) -> Result<String, String> {
    let n = usize::try_from(r.bin_len)
        .ok()
        .filter(|n| *n <= SWAP_TEXT_LEN)
        .ok_or("the name is longer than its field")?;
    let name = std::str::from_utf8(&r.bin[..n]).map_err(|_| "the name is not UTF-8")?;
    if !asv_controller::is_valid_name(name) {
        return Err(format!(
            "{name:?} is not a controller name (1-{} of A-Z a-z 0-9 _ . -)",
            asv_controller::MAX_NAME_LEN
        ));
    }
    Ok(name.to_string())
}

impl Supervisor<'_> {
    /// Whether `epoch` is a remote controller's.
    pub(super) fn is_remote(&self, epoch: u32) -> bool {
        self.joined.iter().any(|j| j.epoch == epoch)
    }

    /// Reserves epoch 1 for the first remote controller (`--wait-for-join`).
    pub(super) fn reserve_first_remote(&mut self) {
        self.epochs.push(Epoch {
            epoch: 1,
            kind: None,
            origin: Origin::Remote,
            activate_at: None,
            launch: Launch::default(),
        });
        self.joined.push(Joined {
            name: None,
            epoch: 1,
        });
    }

    /// A JOIN request: grants an epoch (the reserved epoch 1 first) and replies with it.
    pub(super) fn serve_join(&mut self, r: &SwapRequest) -> Result<()> {
        let name = match (self.opts.remote.is_some(), requested_name(r)) {
            (false, _) => return self.reply(r.id, 1, 0, 0, "this run is not remote (--remote)"),
            (true, Err(why)) => return self.reply(r.id, 1, 0, 0, &why),
            (true, Ok(n)) => n,
        };
        if self.joined.len() >= MAX_JOINS {
            return self.reply(r.id, 1, 0, 0, "too many remote controllers joined this run");
        }
        let epoch = match self.joined.iter_mut().find(|j| j.name.is_none()) {
            Some(j) => {
                j.name = Some(name.clone());
                let epoch = j.epoch;
                // It commands from tick 0: its fallback starts now (and tick 0 waits for
                // it too), not earlier, since nobody knows when the join comes.
                self.ensure_fallback(epoch)?;
                epoch
            }
            None => {
                let epoch = self.epochs.last().map_or(1, |e| e.epoch + 1);
                self.epochs.push(Epoch {
                    epoch,
                    kind: None,
                    origin: Origin::Remote,
                    activate_at: None,
                    launch: Launch::default(),
                });
                self.joined.push(Joined {
                    name: Some(name.clone()),
                    epoch,
                });
                epoch
            }
        };
        // Silence is measured from now: it has not said ready yet.
        self.alive.controller(epoch, monotonic_ns());
        tracing::info!(epoch, name = %name, "a remote controller joined");
        let lockstep = u64::from(self.opts.lockstep);
        self.reply(r.id, 0, epoch, lockstep, &format!("{name}#{epoch} joined"))
    }

    /// A REMOTE request: hands the loop to the named remote controller's newest epoch once
    /// it shadows (answered by [`Supervisor::advance_pending`]).
    pub(super) fn serve_remote_swap(&mut self, r: &SwapRequest, active_epoch: u32) -> Result<()> {
        let name = match requested_name(r) {
            Ok(n) => n,
            Err(why) => return self.reply(r.id, 1, 0, 0, &why),
        };
        let Some(epoch) = self
            .joined
            .iter()
            .rev()
            .find(|j| j.name.as_deref() == Some(name.as_str()))
            .map(|j| j.epoch)
        else {
            let why = format!("no remote controller {name} has joined this run (asv join)");
            return self.reply(r.id, 1, 0, 0, &why);
        };
        let ready = self
            .ready
            .iter()
            .any(|x| x.process == ReadySample::CONTROLLER && x.epoch == epoch);
        let silent_ms = self.remote_silent_ns(epoch) / 1_000_000;
        let why = if epoch == active_epoch {
            Some(format!("{name}#{epoch} is in command already"))
        } else if self.remote_silent(epoch) {
            Some(format!(
                "{name}#{epoch} has sent nothing for {silent_ms} ms (is the link up?); the loop stays where it is"
            ))
        } else if !ready {
            Some(format!("{name}#{epoch} has not said ready yet; try again"))
        } else if epoch < active_epoch {
            Some(format!(
                "{name}#{epoch} was superseded; it rejoins with a new epoch (see asv join)"
            ))
        } else if self.pending.is_some() {
            Some("another swap or restart is in progress; try again".to_string())
        } else {
            None
        };
        if let Some(why) = why {
            return self.reply(r.id, 1, epoch, 0, &why);
        }
        tracing::info!(epoch, name = %name, "swap to a remote controller requested");
        self.pending = Some(Pending::new(epoch, Some(r.id)));
        Ok(())
    }

    /// How long remote controller `epoch` has been silent (no command, no heartbeat).
    fn remote_silent_ns(&self, epoch: u32) -> u64 {
        self.alive.controller_silent_ns(epoch, monotonic_ns())
    }

    /// Whether remote controller `epoch` has been silent for `[remote] link_timeout`.
    pub(super) fn remote_silent(&self, epoch: u32) -> bool {
        self.remote_silent_ns(epoch) as f64 > self.opts.scenario.remote.link_timeout * 1e9
    }

    /// A swap to remote controller `epoch` under way went quiet: before its activation the
    /// request is refused and the loop stays where it is; after it (the plant already
    /// waits for that epoch, the previous controller has left) the fallback takes over.
    pub(super) fn hand_over_went_quiet(
        &mut self,
        epoch: u32,
        activated: bool,
        request: Option<u64>,
        tick: u64,
    ) -> Result<()> {
        let why = format!(
            "the remote controller went quiet during the hand-over ({} ms without a command)",
            self.remote_silent_ns(epoch) / 1_000_000
        );
        if let Some(id) = request {
            self.reply(id, 1, epoch, 0, &why)?;
        }
        self.pending = None;
        if activated {
            self.fail_over(epoch, tick, why)?;
        }
        Ok(())
    }

    /// The fallback's law, when the run is remote.
    fn fallback_kind(&self) -> Option<ControllerKind> {
        self.opts
            .remote
            .as_ref()
            .map(|_| self.opts.scenario.remote.fallback)
    }

    /// Starts the local fallback as a standby when a remote controller is (or will be) in
    /// command and none shadows it: its epoch is newer than the remote one's, so it stays a
    /// standby until [`Supervisor::fail_over`] activates it.
    pub(super) fn ensure_fallback(&mut self, active_epoch: u32) -> Result<()> {
        let alive = self.fallback.is_some_and(|f| f > active_epoch);
        let Some(kind) = self.fallback_kind().filter(|_| !alive) else {
            return Ok(());
        };
        let epoch = self.spawn_controller(Some(kind), Origin::Fallback, &[], Launch::default())?;
        tracing::info!(epoch, "the local fallback shadows the remote controller");
        self.fallback = Some(epoch);
        Ok(())
    }

    /// The remote controller in command went quiet (or commands garbage): the loop goes to
    /// the fallback at once, resuming from the command the plant holds.
    pub(super) fn watch_remote(
        &mut self,
        active_epoch: u32,
        tick: u64,
        failing: Option<String>,
    ) -> Result<()> {
        if !self.is_remote(active_epoch) || self.pending.is_some() {
            return Ok(());
        }
        let link_timeout = self.opts.scenario.remote.link_timeout;
        let silent_ns = self
            .alive
            .controller_silent_ns(active_epoch, monotonic_ns());
        let cause = if silent_ns as f64 > link_timeout * 1e9 {
            format!(
                "no command and no heartbeat for {} ms (remote.link_timeout {link_timeout} s)",
                silent_ns / 1_000_000
            )
        } else if let Some(f) = failing {
            f
        } else {
            return Ok(());
        };
        self.fail_over(active_epoch, tick, cause)
    }

    fn fail_over(&mut self, from: u32, tick: u64, cause: String) -> Result<()> {
        let to = match self.fallback.take().filter(|f| *f > from) {
            Some(f) => f,
            None => {
                let kind = self.fallback_kind().unwrap_or(ControllerKind::Pid);
                self.spawn_controller(Some(kind), Origin::Fallback, &[], Launch::default())?
            }
        };
        let label = |s: &Self, e: u32| format!("{}#{e}", s.name_of(e).as_deref().unwrap_or("?"));
        tracing::warn!(
            tick,
            from,
            to,
            "remote controller lost: {cause}; failing over"
        );
        self.failovers.push(FailoverRecord {
            detected_at_tick: tick,
            from: label(self, from),
            to: label(self, to),
            cause,
        });
        // Activated at once when ready (no request: nobody commands meanwhile).
        self.pending = Some(Pending::new(to, None));
        Ok(())
    }
}
