//! The run's processes: started with the run's arguments, waited for until ready, and reaped
//! (`guard.rs`'s `RunGuard` stops them and removes their files whatever way the supervisor
//! leaves).

use std::time::Duration;

use anyhow::{anyhow, Result};
use asv_controller::ControllerKind;
use asv_ipc::samples::{ControlSample, ReadySample};
use asv_ipc::{monotonic_ns, termination_requested};

use super::epochs::{Epoch, Launch, Origin};
use super::liveness::Liveness;
use super::pins::wait_name;
use super::supervisor::Supervisor;
use crate::live::children::{self, Exit, Role};
use crate::live::registry;

/// How long the loop processes have to say "ready" before tick 0: starting a process and
/// opening its iceoryx2 services takes well under a second; 20 s covers a loaded host.
const READY_TIMEOUT: Duration = Duration::from_secs(20);
/// How long one wait for a ready sample lasts before the children are checked again, so a
/// process that dies during start-up is reported at once.
const READY_POLL: Duration = Duration::from_millis(20);
/// How long a refused swap waits for the candidate's last stderr lines, which may still be in
/// its pipe when its exit is seen.
const LAST_WORDS_WAIT: Duration = Duration::from_millis(300);

/// The arguments every loop process of the run gets.
pub(super) fn common_args(opts: &super::options::RunOptions, prefix: &str) -> Vec<String> {
    let s = &opts.scenario;
    let mut common = vec![
        "--prefix".to_string(),
        prefix.to_string(),
        "--scenario".to_string(),
        s.source.display().to_string(),
        "--duration".to_string(),
        format!("{}", s.duration),
    ];
    if opts.lockstep {
        common.push("--lockstep".into());
    }
    if opts.no_spin {
        common.push("--no-spin".into());
    }
    match (opts.rt_priority, opts.lockstep) {
        (Some(_), true) => tracing::warn!(
            "--rt-priority is ignored in lockstep: processes that spin under SCHED_FIFO starve their peers"
        ),
        (Some(p), false) => common.extend(["--rt-priority".into(), p.to_string()]),
        (None, _) => {}
    }
    common
}

impl Supervisor<'_> {
    fn args(&self, extra: &[String]) -> Vec<String> {
        let mut a = self.common.clone();
        a.extend(extra.iter().cloned());
        a
    }

    /// Starts epoch 1, one standby per scheduled swap (the plant knows the switch ticks), the
    /// plant and the reference; [`Supervisor::await_ready`] waits for them.
    pub(super) fn spawn_all(&mut self) -> Result<()> {
        let opts = self.opts;
        let pins = &opts.tuning.cpu;
        if let Some(cpu) = pins.roles.supervisor {
            let on = asv_node::process::pin_to_cpus(&[cpu])
                .map_err(|e| anyhow!("pinning the supervisor to CPU {cpu}: {e}"))?;
            self.guard.unpin_to = Some(pins.allowed.clone());
            tracing::info!("supervisor: pinned to CPUs {on:?}");
        }
        let first = Launch {
            bin: opts.controller_bin.clone(),
            scenario: None,
        };
        match opts.remote.as_ref().is_some_and(|r| r.first) {
            // Epoch 1 is the first controller that joins; the fallback, started when it
            // joins, shadows it.
            true => self.reserve_first_remote(),
            false => {
                self.spawn_controller(opts.controller, Origin::Initial, &[], first)?;
            }
        }
        let mut plant_args = vec!["--epoch".to_string(), "1".into()];
        for sw in &opts.scenario.swaps_in_run() {
            let e = self.spawn_standby(Some(sw.kind), sw.tick, Launch::default())?;
            plant_args.extend(["--switch".to_string(), format!("{}={e}", sw.tick)]);
        }
        plant_args.extend(pins.args_for(Role::Plant));
        let args = self.args(&plant_args);
        self.guard
            .children
            .push(children::spawn(&opts.bin_dir, Role::Plant, 0, &args)?);
        self.spawn_reference()?;
        self.spawn_bridge()
    }

    /// Waits until every process [`Supervisor::spawn_all`] started is ready, then lists the
    /// run for `asv status`.
    pub(super) fn await_ready(&mut self) -> Result<()> {
        let opts = self.opts;
        let register = |s: &mut Self, first: &str| {
            s.guard.registry = registry::register(s.prefix, &opts.scenario, first, opts.lockstep)
                .map_err(|e| tracing::warn!("not listed by asv status: {e}"))
                .ok();
        };
        if let Some(r) = opts.remote.as_ref().filter(|r| r.first) {
            // The joiner needs the run id before tick 0: listed (and said) now.
            register(self, "remote");
            if opts.progress {
                eprintln!(
                "asv run: session {} waits for a controller to join: asv join {} --run {} --controller KIND",
                    self.prefix, r.listen, self.prefix
                );
            }
        }
        self.wait_ready()?;
        if self.guard.registry.is_none() {
            let first = self.name_of(1).unwrap_or_else(|| "?".into());
            register(self, &first);
        }
        Ok(())
    }

    pub(super) fn spawn_controller(
        &mut self,
        kind: Option<ControllerKind>,
        origin: Origin,
        extra: &[String],
        launch: Launch,
    ) -> Result<u32> {
        let epoch = self.epochs.last().map_or(1, |e| e.epoch + 1);
        let mut a = vec!["--epoch".to_string(), epoch.to_string()];
        if let Some(kind) = kind {
            a.extend(["--kind".to_string(), kind.name().to_string()]);
        }
        a.extend(extra.iter().cloned());
        a.extend(self.opts.tuning.cpu.args_for(Role::Controller));
        if let (Some(wait), false) = (self.opts.tuning.controller_wait, self.opts.lockstep) {
            a.extend(["--wait".to_string(), wait_name(wait).to_string()]);
        }
        let mut args = self.args(&a);
        if let Some(file) = &launch.scenario {
            // This controller takes its settings from another file.
            if let Some(i) = args.iter().position(|a| a == "--scenario") {
                args[i + 1] = file.clone();
            }
        }
        let child = match &launch.bin {
            Some(b) => children::spawn_binary(b, Role::Controller, epoch, &args)?,
            None => children::spawn(&self.opts.bin_dir, Role::Controller, epoch, &args)?,
        };
        self.guard.children.push(child);
        self.epochs.push(Epoch {
            epoch,
            kind,
            origin,
            activate_at: None,
            launch,
        });
        self.alive.controller(epoch, monotonic_ns());
        // A controller started mid-run learns tick 0's time from the control history: say
        // START again, so it is among the newest samples however many swaps came before.
        if let Some(t0) = self.t0 {
            self.tx_control.send(ControlSample::start(t0))?;
        }
        Ok(epoch)
    }

    /// Starts the standby of a scheduled swap, which takes over at tick `at`.
    pub(super) fn spawn_standby(
        &mut self,
        kind: Option<ControllerKind>,
        at: u64,
        launch: Launch,
    ) -> Result<u32> {
        let extra = ["--activate-at".to_string(), at.to_string()];
        let epoch = self.spawn_controller(kind, Origin::Swap, &extra, launch)?;
        if let Some(e) = self.epochs.last_mut() {
            e.activate_at = Some(at);
        }
        Ok(epoch)
    }

    pub(super) fn spawn_reference(&mut self) -> Result<()> {
        let args = self.args(&self.opts.tuning.cpu.args_for(Role::Reference));
        let child = children::spawn(&self.opts.bin_dir, Role::Reference, 0, &args)?;
        self.guard.children.push(child);
        Ok(())
    }

    /// The law controller `epoch` runs: its built-in kind, else the name it gave when it
    /// said "ready" (`None` before then).
    pub(super) fn name_of(&self, epoch: u32) -> Option<String> {
        let e = self.epochs.iter().find(|e| e.epoch == epoch)?;
        if let Some(kind) = e.kind {
            return Some(kind.name().to_string());
        }
        self.ready
            .iter()
            .find(|r| r.process == ReadySample::CONTROLLER && r.epoch == epoch)
            .and_then(|r| r.name.as_str().map(String::from))
    }

    /// Waits until plant, reference and every controller started so far have said "ready".
    fn wait_ready(&mut self) -> Result<()> {
        let patience = match self.opts.remote.as_ref().is_some_and(|r| r.first) {
            true => super::joins::JOIN_WAIT,
            false => READY_TIMEOUT,
        };
        let give_up = monotonic_ns() + patience.as_nanos() as u64;
        loop {
            self.collect_ready()?;
            // The first remote controller joins before tick 0.
            self.serve_swap_requests(0, 1)?;
            let has = |p: u32, e: u32| self.ready.iter().any(|r| r.process == p && r.epoch == e);
            if has(ReadySample::PLANT, 0)
                && has(ReadySample::REFERENCE, 0)
                && (self.opts.remote.is_none() || has(ReadySample::BRIDGE, 0))
                && self
                    .epochs
                    .iter()
                    .all(|e| has(ReadySample::CONTROLLER, e.epoch))
            {
                return Ok(());
            }
            if let Some(f) = self.check_children(0, 1)? {
                return Err(anyhow!("before tick 0: {f}"));
            }
            if termination_requested() {
                return Err(anyhow!("interrupted before tick 0"));
            }
            if monotonic_ns() > give_up {
                return Err(anyhow!(
                    "the loop processes did not become ready within {} s{}",
                    patience.as_secs(),
                    match self.joined.iter().any(|j| j.name.is_none()) {
                        true => " (no remote controller joined: asv join)",
                        false => "",
                    }
                ));
            }
            let poll_until = monotonic_ns() + READY_POLL.as_nanos() as u64;
            if let Some(r) = self.rx_ready.recv_until_ns(poll_until)? {
                note_ready(&mut self.ready, &mut self.alive, r, monotonic_ns());
            }
        }
    }

    /// Reads every ready sample and heartbeat received.
    pub(super) fn collect_ready(&mut self) -> Result<()> {
        let ready = &mut self.ready;
        let alive = &mut self.alive;
        let now = monotonic_ns();
        self.rx_ready
            .drain(&mut |r| note_ready(ready, alive, r, now))?;
        Ok(())
    }

    /// Reaps children; restarts a failed controller or reference; a description of the
    /// failure if the run cannot go on.
    pub(super) fn check_children(
        &mut self,
        tick: u64,
        active_epoch: u32,
    ) -> Result<Option<String>> {
        // Exits with code 0 seen before: the states read since then tell a superseded
        // instance or the run's end from one that quit while it was needed. In lockstep the
        // plant may be far ahead of what was read: judge once the states stop coming.
        let caught_up = !self.opts.lockstep || self.states_seen == self.states_at_last_check;
        self.states_at_last_check = self.states_seen;
        let mut dead_controllers: Vec<(u32, Exit)> = Vec::new();
        for e in std::mem::take(&mut self.clean_exits) {
            if self.final_seen || !self.quit_while_needed(e, tick, active_epoch) {
                continue;
            }
            match caught_up {
                true => dead_controllers.push((e, Exit::Code(0))),
                false => self.clean_exits.push(e),
            }
        }
        let mut dead_reference = None;
        let mut dead_bridge = None;
        for c in &mut self.guard.children {
            let was_running = c.exit.is_none();
            let Some(exit) = c.poll() else { continue };
            let refused = c.role == Role::Controller && self.refused.contains(&c.epoch);
            if !was_running || refused {
                continue; // reaped before, or a refused swap's candidate, killed on purpose
            }
            if self.t0.is_none() && exit == Exit::Code(asv_node::args::EXIT_BAD_INPUT.into()) {
                // Refused its arguments or its scenario before the start: restarting it
                // would only be refused again. Bad input of the run, so asv exits with 2.
                return Err(asv_node::BadInput(format!(
                    "before tick 0: {} (pid {}) refused its input ({exit}); its message is above",
                    c.role.name(),
                    c.pid
                ))
                .into());
            }
            match c.role {
                Role::Plant => {
                    if exit != Exit::Code(0) {
                        return Ok(Some(format!("plant (pid {}) ended with {exit}", c.pid)));
                    }
                }
                Role::Reference => {
                    if exit != Exit::Code(0) {
                        dead_reference = Some(exit);
                    }
                }
                Role::Bridge => {
                    if exit != Exit::Code(0) {
                        dead_bridge = Some(exit);
                    }
                }
                Role::Controller if exit == Exit::Code(0) => self.clean_exits.push(c.epoch),
                Role::Controller => dead_controllers.push((c.epoch, exit)),
            }
        }
        if let Some(exit) = dead_reference {
            if let Some(f) = self.restart_reference(tick, exit)? {
                return Ok(Some(f));
            }
        }
        if let Some(exit) = dead_bridge {
            if let Some(f) = self.restart_bridge(tick, exit)? {
                return Ok(Some(f));
            }
        }
        // Only the active instance, the newest one and a standby before its tick matter; an
        // older one that failed has been replaced already.
        let dead_controller = dead_controllers
            .into_iter()
            .rev()
            .find(|&(e, _)| self.needed(e, tick, active_epoch));
        match dead_controller {
            Some((epoch, exit)) => self.replace_dead_controller(epoch, exit, tick, active_epoch),
            None => Ok(None),
        }
    }

    /// Whether controller `epoch` is still needed: the active instance or a newer one, the
    /// newest, or a standby before its tick.
    fn needed(&self, epoch: u32, tick: u64, active_epoch: u32) -> bool {
        let newest = self.epochs.iter().map(|e| e.epoch).max().unwrap_or(1);
        epoch >= active_epoch
            || epoch == newest
            || self.standby_tick(epoch).is_some_and(|t| t > tick)
    }

    /// Whether controller `epoch`, which exited with code 0, did so while it was needed: it
    /// commands (its command was applied last and the newest state still names it), it is
    /// the swap or restart under way, or a standby before its tick. Not the newest as such:
    /// a restarted instance superseded at a scheduled swap is newer than the standby that
    /// supersedes it. Nor the one whose successor's first command the plant is waiting for:
    /// in lockstep that wait is a pause in the states, and the last applied command is still
    /// the superseded instance's (it was taken for one that quit, and restarted).
    fn quit_while_needed(&self, epoch: u32, tick: u64, active_epoch: u32) -> bool {
        let named = self.newest_state.is_none_or(|(_, e)| e == epoch);
        (epoch == active_epoch && named)
            || self.pending.as_ref().is_some_and(|p| p.epoch == epoch)
            || self.standby_tick(epoch).is_some_and(|t| t > tick)
    }

    /// A needed controller ended: a swap candidate's request is refused, a standby is
    /// replaced for its tick, the active one is restarted.
    fn replace_dead_controller(
        &mut self,
        epoch: u32,
        exit: Exit,
        tick: u64,
        active_epoch: u32,
    ) -> Result<Option<String>> {
        if self.fallback == Some(epoch) && self.pending.as_ref().is_none_or(|p| p.epoch != epoch) {
            return self.replace_fallback(epoch, exit, tick, active_epoch);
        }
        if self.pending.as_ref().is_some_and(|p| p.epoch == epoch) {
            let p = self.pending.take();
            if let Some(id) = p.and_then(|p| p.request) {
                self.refused.push(epoch);
                // Its own last word (a Python traceback's last line, say), which the caller
                // of asv swap would otherwise never see.
                let prefix = Role::Controller.prefix(epoch);
                let why = match crate::live::console::last_line(&prefix, LAST_WORDS_WAIT) {
                    Some(said) => format!("the new controller ended with {exit}: {said}"),
                    None => format!("the new controller ended with {exit}"),
                };
                self.reply(id, 1, epoch, 0, &why)?;
                return Ok(None);
            }
        }
        if let Some(at) = self.standby_tick(epoch).filter(|t| *t > tick) {
            return self.replace_standby(epoch, at, tick, &format!("ended with {exit}"));
        }
        if epoch >= active_epoch {
            let why = match exit {
                Exit::Code(0) => "exited with code 0 before the run's end".to_string(),
                _ => format!("ended with {exit}"),
            };
            return self.replace_controller(epoch, tick, &why, false);
        }
        Ok(None)
    }

    /// The tick a scheduled swap's standby `epoch` takes over at, if it is one.
    pub(super) fn standby_tick(&self, epoch: u32) -> Option<u64> {
        self.epochs
            .iter()
            .find(|e| e.epoch == epoch)
            .and_then(|e| e.activate_at)
    }

    /// A failure at the end of a run that otherwise completed: the plant's exit status.
    pub(super) fn plant_failure(&self) -> Option<String> {
        self.guard
            .children
            .iter()
            .filter(|c| c.role == Role::Plant)
            .find_map(|c| c.exit.filter(|e| *e != Exit::Code(0)))
            .map(|exit| format!("the plant ended with {exit}"))
    }
}

/// A ready sample or heartbeat: who is ready, and a sign of life of a controller epoch.
fn note_ready(ready: &mut Vec<ReadySample>, alive: &mut Liveness, r: ReadySample, now: u64) {
    alive.ready(&r, now);
    if !ready.contains(&r) {
        ready.push(r);
    }
}
