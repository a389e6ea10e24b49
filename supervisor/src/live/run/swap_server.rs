//! Serving `asv swap`: each request is checked, starts a standby controller that shadows the
//! active one, is activated once warm, and is answered when the plant applies its commands.

use std::path::Path;
use std::time::Duration;

use anyhow::Result;
use asv_ipc::monotonic_ns;
use asv_ipc::samples::{ControlSample, ReadySample, SwapReply, SwapRequest};
use asv_node::scenario::Scenario;

use super::epochs::{Launch, Origin};
use super::pending::Pending;
use super::recorder::Recorder;
use super::supervisor::Supervisor;
use crate::live::children::Role;
use crate::live::registry;

/// Shadow commands a swapped-in controller must have sent before it is activated.
const SHADOW_TICKS_BEFORE_SWAP: u64 = 20;
/// How long a started controller has to take over before it is given up on (and killed):
/// start-up takes well under a second, and a swap shadows for 20 ticks (0.2 s) first.
const TAKE_OVER_TIMEOUT: Duration = Duration::from_secs(10);
/// `asv swap` requests held between two supervisor polls (one a person types is enough; a
/// script may send a few at once).
pub(super) const SWAP_REQUEST_BUFFER: usize = 16;

impl Supervisor<'_> {
    /// Activates a started controller once it is ready; answers its swap request once the
    /// plant applies its commands (or gives up after [`TAKE_OVER_TIMEOUT`]).
    pub(super) fn advance_pending(&mut self, rec: &Recorder, active_epoch: u32) -> Result<()> {
        let Some(p) = self.pending.clone() else {
            return Ok(());
        };
        let ready = self
            .ready
            .iter()
            .any(|r| r.process == ReadySample::CONTROLLER && r.epoch == p.epoch);
        // A controller ashore must be heard from now, not only once: the link may be down.
        let applied = active_epoch >= p.epoch || rec.has_applied(p.epoch);
        // (A standby in lockstep sends nothing: there it is activated at once.)
        if !self.opts.lockstep && self.is_remote(p.epoch) && !applied && self.remote_silent(p.epoch)
        {
            let tick = rec.applied_done();
            return self.hand_over_went_quiet(p.epoch, p.activated, p.request, tick);
        }
        // A swapped-in controller shadows the active one first (realtime): activate it once
        // its commands have been arriving for a while, so every connection to it is up and
        // warm when it takes over. A restart (nobody is commanding) goes at once.
        let warm = self.opts.lockstep
            || p.request.is_none()
            || rec.commands_from(p.epoch) >= SHADOW_TICKS_BEFORE_SWAP;
        if ready && warm && !p.activated {
            self.tx_control
                .send(ControlSample::activate_epoch(p.epoch, 0))?;
            if let Some(pp) = &mut self.pending {
                pp.activated = true;
            }
        }
        if applied {
            let tick = rec.epoch_since(p.epoch);
            let name = self.name_of(p.epoch);
            if let Some(id) = p.request {
                let msg = format!(
                    "{}#{} active from tick {tick}",
                    name.as_deref().unwrap_or("?"),
                    p.epoch
                );
                self.reply(id, 0, p.epoch, tick, &msg)?;
            }
            if self.is_remote(p.epoch) {
                self.ensure_fallback(p.epoch)?;
            }
            // `asv status` names the instance in command, after swaps and restarts alike.
            if let (Some(path), Some(name)) = (&self.guard.registry, name) {
                let _ = registry::update_controller(path, &format!("{name}#{}", p.epoch));
            }
            self.pending = None;
        } else if monotonic_ns() > p.started_ns + TAKE_OVER_TIMEOUT.as_nanos() as u64 {
            if let Some(id) = p.request {
                let msg = format!(
                    "the new controller did not become ready within {} s",
                    TAKE_OVER_TIMEOUT.as_secs()
                );
                self.reply(id, 1, p.epoch, 0, &msg)?;
            }
            // Refused: its whole group is killed and reaped now, so the slot is free at once,
            // and it is neither restarted nor counted against the active controller.
            if p.request.is_some() {
                self.refused.push(p.epoch);
            }
            if let Some(c) = self
                .guard
                .children
                .iter_mut()
                .find(|c| c.role == Role::Controller && c.epoch == p.epoch)
            {
                c.kill();
            }
            self.pending = None;
        }
        Ok(())
    }

    /// Answers request `id` (`status` 0: done; 1: refused), the message cut to what fits.
    pub(super) fn reply(
        &self,
        id: u64,
        status: u32,
        epoch: u32,
        tick: u64,
        message: &str,
    ) -> Result<()> {
        let mut r = SwapReply {
            id,
            status,
            epoch,
            tick,
            ..SwapReply::default()
        };
        let bytes = message.as_bytes();
        // Cut at a character, so that a long message still reads as UTF-8.
        let n = (0..=bytes.len().min(r.message.len()))
            .rev()
            .find(|&n| message.is_char_boundary(n))
            .unwrap_or(0);
        r.message[..n].copy_from_slice(&bytes[..n]);
        r.message_len = n as u32;
        self.tx_swap.send(r)?;
        Ok(())
    }

    /// Serves each request: a swap to a controller started here ([`SwapRequest::START`]),
    /// a remote controller's join or a swap to it (see [`super::ashore`]). Before tick 0
    /// only joins are served.
    pub(super) fn serve_swap_requests(&mut self, tick: u64, active_epoch: u32) -> Result<()> {
        let mut requests = Vec::new();
        self.rx_swap.drain(&mut |r| requests.push(r))?;
        for r in requests {
            match (r.mode, self.t0.is_some()) {
                (SwapRequest::JOIN, _) => self.serve_join(&r)?,
                (_, false) => self.reply(r.id, 1, 0, 0, "the run has not started yet")?,
                (SwapRequest::START, true) => self.serve_start(r, tick)?,
                (SwapRequest::REMOTE, true) => self.serve_remote_swap(&r, active_epoch)?,
                (mode, true) => {
                    self.reply(r.id, 1, 0, 0, &format!("unknown request mode {mode}"))?
                }
            }
        }
        Ok(())
    }

    /// A swap to a controller started on this host.
    fn serve_start(&mut self, r: SwapRequest, tick: u64) -> Result<()> {
        // Every request is checked first, whatever else is going on.
        let (kind, launch) = match crate::live::swap::check_request(&r) {
            Ok(c) => (
                c.kind,
                Launch {
                    bin: c.bin,
                    scenario: c.scenario,
                },
            ),
            Err(why) => return self.reply(r.id, 1, 0, 0, &why),
        };
        if let Some(file) = &launch.scenario {
            if let Err(why) = compatible_settings(&self.opts.scenario, Path::new(file)) {
                return self.reply(r.id, 1, 0, 0, &why);
            }
        }
        if self.pending.is_some() {
            let why = "another swap or restart is in progress; try again";
            return self.reply(r.id, 1, 0, 0, why);
        }
        let spawned = self.spawn_controller(kind, Origin::Swap, &[], launch);
        match spawned {
            Ok(epoch) => {
                tracing::info!(tick, epoch, ?kind, "swap requested");
                self.pending = Some(Pending::new(epoch, Some(r.id)));
            }
            Err(e) => self.reply(r.id, 1, 0, 0, &format!("cannot start it: {e:#}"))?,
        }
        Ok(())
    }
}

/// Whether a controller may take its settings from `file` in this run: it must be a valid
/// scenario whose tick (`simulation.dt`) is the run's, since the loop's schedule cannot change.
fn compatible_settings(run: &Scenario, file: &Path) -> Result<(), String> {
    let other = Scenario::load(file).map_err(|e| e.to_string())?;
    if other.dt != run.dt {
        return Err(format!(
            "{}: simulation.dt: {} s differs from the running loop's {} s; the tick cannot change during a run",
            file.display(),
            other.dt,
            run.dt
        ));
    }
    Ok(())
}
