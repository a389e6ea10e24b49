//! `asv run`: the multi-process loop. Starts plant, reference and controller under a fresh
//! iceoryx2 prefix, waits until all are ready, starts tick 0, records every tick (state,
//! reference, applied command) without losing one, collects the timing, and stops and cleans
//! up everything on completion, failure or Ctrl-C.
//!
//! This file is the supervision loop; each concern it polls lives in its own module.

mod ashore;
mod bridge;
mod epochs;
mod guard;
mod joins;
mod liveness;
mod options;
mod pending;
mod pins;
pub mod policy;
mod processes;
mod progress;
mod recorder;
pub mod remote;
pub mod restart;
mod roster;
mod slots;
mod supervisor;
mod swap_server;
mod tally;
mod timing;

use std::time::Duration;

use anyhow::{Context, Result};
use asv_ipc::samples::{ControlSample, ReadySample, RecorderProgress, SwapReply, SwapRequest};
use asv_ipc::{monotonic_ns, termination_requested, Session};

use asv_run_folder::record::{ControllerLabel, TickRecord};
use asv_run_folder::timing_json::{HostNoise, StartupMs};
use guard::RunGuard;
pub use joins::{JOIN_WAIT, MAX_JOINS};
use liveness::{Health, Liveness};
pub use options::{RunOptions, RunReport};
pub use pins::{wait_name, CpuPins, CpuPinsError, Tuning};
use policy::Restarts;
use progress::Progress;
use recorder::{Inputs, Recorder};
use supervisor::Supervisor;
use swap_server::SWAP_REQUEST_BUFFER;
use tally::RecordContext;

/// How far ahead of the START sample tick 0 is set in realtime, so that every process has
/// read START before tick 0 is due (they all wait on the control service already). Lockstep
/// needs none: nothing is due at a time there, each process starts when it reads START.
const START_LEAD: Duration = Duration::from_millis(20);
/// How often the supervisor drains the recorder in lockstep: the loop runs at >100k ticks/s,
/// and the 4096-sample buffers must never overflow between two drains.
const LOCKSTEP_POLL: Duration = Duration::from_millis(2);
/// How often it drains in realtime: once a 10 ms tick, so a fault is seen within a tick,
/// in the middle of the tick (see [`asv_ipc::next_mid_tick_ns`]).
const REALTIME_POLL: Duration = Duration::from_millis(10);
/// How long samples still in flight get to arrive after a failure, before it is declared.
const IN_FLIGHT_GRACE: Duration = Duration::from_millis(20);
/// How long children have to leave after a failure or Ctrl-C before SIGTERM: those blocked
/// on a dead peer never leave by themselves.
const FAILURE_GRACE: Duration = Duration::from_millis(150);
/// How long children have to leave after a complete run: they saw the final state and are
/// already leaving.
const COMPLETE_GRACE: Duration = Duration::from_secs(1);

/// Where a live run's rows go, and when the run reached tick 0.
pub trait RowSink {
    /// Tick 0 was applied: the run has begun, so its folder may be made now (a run that never
    /// gets here leaves none), long before its first row, which waits for the samples of
    /// its tick to settle (10 s in realtime).
    fn started(&mut self) -> Result<()> {
        Ok(())
    }

    /// A complete tick's row, in tick order.
    fn row(&mut self, r: &TickRecord) -> Result<()>;
}

impl<F: FnMut(&TickRecord) -> Result<()>> RowSink for F {
    fn row(&mut self, r: &TickRecord) -> Result<()> {
        self(r)
    }
}

/// Runs the loop across processes, keeping no rows (benchmarks want only the timing).
pub fn run(opts: &RunOptions) -> Result<RunReport> {
    run_into(opts, &mut |_: &TickRecord| Ok(()))
}

/// Runs the loop across processes and hands every complete tick's row to `sink` as it is
/// recorded (in tick order, a bounded window behind the loop). An error of `sink` ends the run.
pub fn run_into(opts: &RunOptions, sink: &mut dyn RowSink) -> Result<RunReport> {
    let t_run = monotonic_ns();
    let prefix = asv_ipc::unique_prefix(crate::live::registry::RUN_TAG);
    let mut guard = RunGuard::new(&prefix);
    let report = {
        let session = Session::open(&prefix, "supervisor").context("joining the run")?;
        let mut sup = Supervisor::new(opts, &prefix, &session, &mut guard, t_run)?;
        sup.supervise(sink)
    };
    drop(guard);
    report
}

/// Why a run stopped on a signal (its failure, and the partial log's reason).
pub fn interrupted() -> &'static str {
    match asv_ipc::hangup_received() {
        true => "interrupted (SIGHUP: the terminal hung up)",
        false => "interrupted (SIGINT/SIGTERM)",
    }
}

impl<'a> Supervisor<'a> {
    fn new(
        opts: &'a RunOptions,
        prefix: &'a str,
        session: &'a Session,
        guard: &'a mut RunGuard,
        t_run: u64,
    ) -> Result<Self> {
        let rt = &opts.scenario.realtime;
        Ok(Self {
            opts,
            prefix,
            session,
            guard,
            common: processes::common_args(opts, prefix),
            epochs: Vec::new(),
            pending: None,
            refused: Vec::new(),
            clean_exits: Vec::new(),
            final_seen: false,
            states_seen: 0,
            states_at_last_check: 0,
            newest_state: None,
            restarts: Vec::new(),
            joined: Vec::new(),
            fallback: None,
            failovers: Vec::new(),
            policy: Restarts::new(rt.max_restarts, Duration::from_secs_f64(rt.restart_window)),
            ready: Vec::new(),
            alive: Liveness::default(),
            tx_control: session.sender::<ControlSample>()?,
            tx_recorder: session.sender::<RecorderProgress>()?,
            rx_ready: session.receiver::<ReadySample>()?,
            rx_swap: session.poller::<SwapRequest>(SWAP_REQUEST_BUFFER)?,
            tx_swap: session.sender::<SwapReply>()?,
            t0: None,
            cpu_at_t0: None,
            t_run,
            startup: StartupMs::default(),
        })
    }

    fn supervise(&mut self, rows: &mut dyn RowSink) -> Result<RunReport> {
        let mut begun = false;
        let opts = self.opts;
        let s = &opts.scenario;
        self.spawn_all()?;
        // While the children start: the recorder's inputs are among the services the run
        // creates, and they are connected before START (nothing is published before it).
        let inputs = Inputs::open(self.session)?;
        self.await_ready()?;
        let t0 = self.start()?;
        let mut progress = Progress::new(opts.progress, s.ticks());
        let mut rec = Recorder::new(s.ticks(), self.first_label());
        let schedule = (!opts.lockstep).then(|| (t0, (s.dt * 1e9).round() as u64));
        let mut health = Health::new(schedule, s.realtime.hang_timeout);
        let mut mark = 0;
        // A signal ends the run with its partial log, whatever fails after it (an iceoryx2
        // call that the signal interrupted): the run is "interrupted", never "failed".
        macro_rules! or_stop {
            ($step:expr) => {
                match $step {
                    Ok(v) => v,
                    Err(e) if termination_requested() => {
                        tracing::debug!("after the signal: {e:#}");
                        break Some(interrupted().to_string());
                    }
                    Err(e) => return Err(e.into()),
                }
            };
        }
        let failure = loop {
            or_stop!(self.receive(&inputs, &mut rec, &mut health));
            if !begun && rec.applied_done() > 0 {
                begun = true;
                or_stop!(rows.started());
            }
            if opts.lockstep && rec.applied_done() > mark {
                // Everything up to here is out of the buffers: the plant may run on.
                mark = rec.applied_done();
                or_stop!(self
                    .tx_recorder
                    .send(RecorderProgress { applied_done: mark }));
            }
            health.catch_up(&rec);
            or_stop!(rec.flush(&self.record_context(t0), &mut |r| rows.row(r)));
            if rec.complete() {
                break None;
            }
            if termination_requested() {
                break Some(interrupted().to_string());
            }
            let tick = rec.applied_done();
            // Late joiners (swap, restart) get START from the control history.
            or_stop!(self.tx_control.update_connections());
            // Heartbeats too: read before the active controller is judged below.
            or_stop!(self.collect_ready());
            or_stop!(self.advance_pending(&rec, health.active_epoch()));
            or_stop!(self.serve_swap_requests(tick, health.active_epoch()));
            if let Some(f) = or_stop!(self.check_children(tick, health.active_epoch())) {
                std::thread::sleep(IN_FLIGHT_GRACE);
                or_stop!(inputs.drain_into(&mut rec));
                break (!rec.complete()).then_some(f);
            }
            if let Some(f) = or_stop!(self.judge_active(&mut health, tick)) {
                break Some(f);
            }
            self.report_status(&mut progress, &mut health, rec.applied_done());
            self.pause(schedule);
        };
        let t_end = monotonic_ns();
        progress.finish();
        self.finish(&mut rec, &mut |r| rows.row(r), t_end, failure)
    }

    /// The label of the rows before epoch 1's first command: its name (it said it when
    /// ready), else the scenario's default law.
    fn first_label(&self) -> ControllerLabel {
        self.name_of(1)
            .and_then(|n| ControllerLabel::named(&n, 1))
            .unwrap_or_else(|| ControllerLabel::builtin(self.opts.scenario.default_controller, 1))
    }

    /// A live controller that no longer commands (hung, or emitting garbage) is replaced,
    /// unless a swap or restart is already pending. Returns the run's failure when the
    /// restarts are used up.
    fn judge_active(&mut self, health: &mut Health, tick: u64) -> Result<Option<String>> {
        let active = health.active_epoch();
        if self.pending.is_none() && self.is_remote(active) {
            // A remote controller is never restarted from here: the fallback takes over.
            let failing = health.failing(&self.alive, monotonic_ns());
            self.watch_remote(active, tick, failing)?;
            if self.pending.is_some() {
                health.replaced();
            }
        } else if self.pending.is_none() {
            if let Some(reason) = health.failing(&self.alive, monotonic_ns()) {
                let epoch = health.active_epoch();
                if let Some(f) = self.replace_controller(epoch, tick, &reason, true)? {
                    return Ok(Some(f));
                }
                health.replaced();
            }
        }
        Ok(None)
    }

    /// Sleeps until the next look at the run: realtime mid-tick (never at t_k, when plant
    /// and controller both run), lockstep after a short poll.
    fn pause(&self, schedule: Option<(u64, u64)>) {
        let poll = if self.opts.lockstep {
            LOCKSTEP_POLL
        } else {
            REALTIME_POLL
        };
        match schedule {
            // Realtime: wake mid-tick, never at t_k, when plant and controller both run.
            Some((t0, period)) => {
                let now = monotonic_ns();
                let wake = asv_ipc::next_mid_tick_ns(t0, period, now + 1);
                std::thread::sleep(Duration::from_nanos(wake - now));
            }
            None => std::thread::sleep(poll),
        }
    }

    /// Tick 0, a moment from now: the START sample every process waits for.
    fn start(&mut self) -> Result<u64> {
        let lead = if self.opts.lockstep {
            0
        } else {
            START_LEAD.as_nanos() as u64
        };
        let t0 = monotonic_ns() + lead;
        self.tx_control.send(ControlSample::start(t0))?;
        self.t0 = Some(t0);
        let joined: Vec<_> = self
            .ready
            .iter()
            .map(|r| (r.t_join_ns, r.t_node_ns, r.t_ports_ns))
            .collect();
        self.startup = StartupMs::from_milestones(self.t_run, &joined, t0);
        self.cpu_at_t0 = crate::host::CpuTimes::now();
        self.alive.start_at(t0);
        let (prefix, ticks) = (self.prefix, self.opts.scenario.ticks());
        tracing::info!(prefix = %prefix, ticks, lockstep = self.opts.lockstep, "tick 0 starts");
        if self.opts.progress {
            eprintln!("asv run: session {prefix} (asv swap KIND --run {prefix})");
        }
        Ok(t0)
    }

    /// Hands every sample received to the recorder, noting who showed life.
    fn receive(&mut self, inputs: &Inputs, rec: &mut Recorder, health: &mut Health) -> Result<()> {
        let final_seen = &mut self.final_seen;
        let states_seen = &mut self.states_seen;
        let newest_state = &mut self.newest_state;
        inputs.state.drain(&mut |v| {
            *final_seen |= v.is_final();
            *states_seen += 1;
            if !v.is_final() && newest_state.is_none_or(|(k, _)| v.k >= k) {
                *newest_state = Some((v.k, v.active_epoch));
            }
            health.state(&v);
            rec.state(v)
        })?;
        inputs.reference.drain(&mut |v| rec.reference(v))?;
        let now = monotonic_ns();
        rec.expect(self.pending.as_ref().map(|p| p.epoch), self.fallback);
        let alive = &mut self.alive;
        inputs.command.drain(&mut |v| {
            alive.controller(v.epoch, now);
            rec.command(v)
        })?;
        let mut plant_ticked = false;
        inputs.applied.drain(&mut |v| {
            plant_ticked = true;
            rec.applied(v)
        })?;
        if plant_ticked {
            self.alive.plant(now);
        }
        Ok(())
    }

    fn record_context(&self, t0: u64) -> RecordContext<'_> {
        RecordContext {
            scenario: &self.opts.scenario,
            epochs: &self.epochs,
            lockstep: self.opts.lockstep,
            t0,
        }
    }

    /// Stops every process, writes the ticks still held and builds the report.
    fn finish(
        &mut self,
        rec: &mut Recorder,
        sink: &mut dyn FnMut(&TickRecord) -> Result<()>,
        t_end: u64,
        mut failure: Option<String>,
    ) -> Result<RunReport> {
        // Ask everyone to stop; those still waiting for a tick exit at once.
        let _ = self.tx_control.send(ControlSample::stop(u64::MAX));
        let grace = if failure.is_some() {
            FAILURE_GRACE
        } else {
            COMPLETE_GRACE
        };
        self.guard.stop_all(grace);
        if failure.is_none() {
            failure = self.plant_failure();
        }
        let t0 = self.t0.unwrap_or(t_end);
        rec.write_until(
            rec.applied_done().min(rec.ticks()),
            &self.record_context(t0),
            sink,
        )?;
        let summary = timing::RunSummary {
            lockstep: self.opts.lockstep,
            complete: failure.is_none(),
            t0,
            t_end,
            restarts: &self.restarts,
            memory: self.guard.peak_memory(),
            cpu: self.guard.cpu_percent(),
            rt_priority: self.opts.rt_priority,
            host: HostNoise {
                steal_percent: match (self.cpu_at_t0, crate::host::CpuTimes::now()) {
                    (Some(a), Some(b)) => a.steal_percent_until(&b),
                    _ => 0.0,
                },
                involuntary_context_switches: self.guard.involuntary_switches(),
            },
            startup: self.startup,
        };
        let mut timing = timing::assemble(rec.tally(), &summary);
        timing.failovers = std::mem::take(&mut self.failovers);
        if self.opts.remote.is_some() {
            timing.remote = remote::read_stats(self.prefix);
        }
        Ok(RunReport {
            prefix: self.prefix.to_string(),
            ticks: rec.tally().rows,
            timing,
            failure,
            scheduling: self.guard.plant_scheduling(),
        })
    }
}
