//! `asv run`: the multi-process loop. Starts plant, reference and controller under a fresh
//! iceoryx2 prefix, waits until all are ready, starts tick 0, records every tick (state,
//! reference, applied command) without losing one, collects the timing, and stops and cleans
//! up everything on completion, failure or Ctrl-C.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{anyhow, Context, Result};
use asv_controller::ControllerKind;
use asv_ipc::samples::{
    AppliedSample, CommandSample, ControlSample, ReadySample, ReferenceSample, StateSample,
    SwapReply, SwapRequest,
};
use asv_ipc::{monotonic_ns, termination_requested, Session, RECORDER_BUFFER};
use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

use crate::children::{self, Child, Role};
use crate::record::{ControllerLabel, TickRecord};
use crate::registry;
use crate::restart::Restarts;
use crate::scenario::Scenario;
use crate::wire::kind_from_wire;

/// Options of a multi-process run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The validated scenario.
    pub scenario: Scenario,
    /// Controller of epoch 1.
    pub controller: ControllerKind,
    /// Lockstep (as fast as possible) instead of realtime.
    pub lockstep: bool,
    /// SCHED_FIFO priority for the loop processes, where permitted.
    pub rt_priority: Option<i32>,
    /// Where `asv-plant`, `asv-controller` and `asv-reference` are.
    pub bin_dir: PathBuf,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// Never busy-poll (the blocking baseline).
    pub no_spin: bool,
    /// Test-only: a deliberate failure of the first controller (`crash-at=N`, `hang-at=N`,
    /// `nan-at=N`).
    pub fault: Option<String>,
}

/// Latency percentiles in µs (`timing.json`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct LatencyStats {
    /// Number of samples.
    pub samples: u64,
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest.
    pub max: f64,
}

impl LatencyStats {
    /// From a histogram of ns values.
    pub fn from_ns(h: &Histogram<u64>) -> Self {
        if h.is_empty() {
            return Self::default();
        }
        let us = |q: f64| h.value_at_quantile(q) as f64 / 1_000.0;
        Self {
            samples: h.len(),
            p50: us(0.5),
            p90: us(0.9),
            p99: us(0.99),
            p999: us(0.999),
            max: h.max() as f64 / 1_000.0,
        }
    }
}

/// A controller swap (`timing.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SwapRecord {
    /// First tick of the new controller.
    pub tick: u64,
    /// Old controller, e.g. `pid#1`.
    pub from: String,
    /// New controller, e.g. `fuzzy-pid#2`.
    pub to: String,
    /// `max_i |τ_k − τ_{k−1}|` at the swap tick.
    pub command_jump: f64,
}

/// A process restart (`timing.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RestartRecord {
    /// Tick at which the failure was detected.
    pub tick: u64,
    /// `plant`, `controller` or `reference`.
    pub process: String,
    /// What happened.
    pub reason: String,
}

/// Where the loop latency goes, medians in µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Breakdown {
    /// Plant publishes `state_k` → controller holds `state_k` and `ref_k`.
    pub state_to_controller: LatencyStats,
    /// Controller holds its inputs → publishes `cmd_k`.
    pub controller_compute: LatencyStats,
    /// Controller publishes `cmd_k` → plant holds it.
    pub command_to_plant: LatencyStats,
}

/// Peak resident set size per process, KiB.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Memory {
    /// `asv-plant`.
    pub plant: u64,
    /// `asv-controller` (largest of its instances).
    pub controller: u64,
    /// `asv-reference`.
    pub reference: u64,
    /// The supervisor itself.
    pub supervisor: u64,
}

/// How a run paces its ticks (`timing.json`'s `mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Ticks on the wall clock, one every `dt`.
    Realtime,
    /// Ticks as fast as the loop goes, each after the previous one completes.
    Lockstep,
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Mode::Realtime => "realtime",
            Mode::Lockstep => "lockstep",
        })
    }
}

/// `timing.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// `realtime` or `lockstep`.
    pub mode: Mode,
    /// False when the run ended early (interrupted or failed).
    pub complete: bool,
    /// Ticks recorded.
    pub ticks: u64,
    /// Ticks at which the plant applied the failsafe because `cmd_k` was late.
    pub deadline_misses: u64,
    /// Samples the recorder did not receive (gaps in `k`).
    pub lost_samples: u64,
    /// Commands the plant refused (non-finite or out of range).
    pub rejected_commands: u64,
    /// Ticks the plant skipped under the failsafe because it was behind its schedule
    /// (stopped, or starved of CPU), told apart from the controller's deadline misses.
    pub skipped_ticks: u64,
    /// The skipped ticks as inclusive ranges `[first, last]`.
    pub skipped_ranges: Vec<[u64; 2]>,
    /// How late the plant woke for tick `k` after `t₀ + k·period` (realtime only).
    pub wake_lateness_us: LatencyStats,
    /// Plant publishes `state_k` → plant holds `cmd_k`.
    pub loop_latency_us: LatencyStats,
    /// Controller swaps.
    pub swaps: Vec<SwapRecord>,
    /// Process restarts.
    pub restarts: Vec<RestartRecord>,
    /// Where the loop latency goes.
    pub breakdown_us: Breakdown,
    /// Peak memory per process.
    pub memory_kib: Memory,
    /// Wall-clock time from tick 0 to the last recorded tick, s.
    pub wall_time_s: f64,
    /// Ticks per second of wall-clock time.
    pub ticks_per_second: f64,
    /// SCHED_FIFO priority asked for.
    pub rt_priority: Option<i32>,
}

/// What a run produced; `failure` is set (and the log partial) when it did not complete.
#[derive(Debug)]
pub struct RunReport {
    /// The run's iceoryx2 prefix (its id).
    pub prefix: String,
    /// Rows handed to the sink: one per complete tick, in order.
    pub ticks: u64,
    /// Timing and incident counts.
    pub timing: Timing,
    /// Why the run ended early, if it did.
    pub failure: Option<String>,
}

/// What the recorder keeps of a command: who produced it and with which gains.
#[derive(Debug, Clone, Copy)]
struct CommandSlot {
    epoch: u32,
    kind: u32,
    gains: [f64; 9],
    t_receive_ns: u64,
    t_publish_ns: u64,
}

/// Ticks the recorder holds before writing them: a few of the 4096-sample buffers it drains,
/// so every sample still in flight for a tick has a slot, and memory is bounded whatever the
/// run's length.
const WINDOW: u64 = 4 * RECORDER_BUFFER as u64;
/// Ticks a tick waits behind the newest applied one before it is written. Every sample of
/// tick `k` is published before `applied_k`, but a publisher preempted half-way through
/// delivering to its subscribers may reach the recorder late; in realtime this is 10 s.
const SETTLE_TICKS: u64 = 1024;

/// What has been received of one tick.
#[derive(Debug, Clone, Copy)]
struct Slot {
    /// The tick this slot holds (slots are reused every [`WINDOW`] ticks).
    k: u64,
    state: Option<StateSample>,
    reference: Option<ReferenceSample>,
    applied: Option<AppliedSample>,
    commands: [Option<CommandSlot>; 2],
}

impl Slot {
    fn empty(k: u64) -> Self {
        Self {
            k,
            state: None,
            reference: None,
            applied: None,
            commands: [None, None],
        }
    }
}

/// Everything received, in a ring of [`WINDOW`] ticks: a tick is written to the log (or
/// counted as lost) once the drain after its applied command has passed, since every sample
/// of a tick is published before that tick's applied command.
struct Recorder {
    ticks: u64,
    slots: Vec<Slot>,
    /// Ticks below this are written (or lost); their slots are free.
    written: u64,
    /// `applied_done` at the previous [`Recorder::flush`].
    mark: u64,
    final_seen: bool,
    applied_done: u64,
    /// Commands received per epoch (a standby's shadow commands count too).
    commands_by_epoch: std::collections::HashMap<u32, u64>,
    /// `(first tick, epoch)` at every change of the applied command's epoch.
    applied_epochs: Vec<(u64, u32)>,
    /// What the written ticks add up to.
    tally: Tally,
}

/// At most this many skipped ranges are listed in `timing.json` (a host that stalls all the
/// time would otherwise grow the list with the run); the count is always exact.
const MAX_SKIPPED_RANGES: usize = 1000;

/// Running totals of the ticks written so far (`timing.json`).
struct Tally {
    wake: Histogram<u64>,
    lat: Histogram<u64>,
    s2c: Histogram<u64>,
    comp: Histogram<u64>,
    c2p: Histogram<u64>,
    rows: u64,
    lost: u64,
    misses: u64,
    rejected: u64,
    skipped: u64,
    /// Skipped ticks as inclusive ranges (a few entries: one per stall of the plant).
    skipped_ranges: Vec<[u64; 2]>,
    last_label: ControllerLabel,
    last_gains: [f64; 9],
    last_tau: Option<[f64; 3]>,
    swaps: Vec<SwapRecord>,
}

impl Recorder {
    fn new(ticks: u64, first: ControllerKind) -> Self {
        let hist = || Histogram::<u64>::new(3).expect("3 significant digits is valid");
        Self {
            ticks,
            slots: (0..ticks.min(WINDOW)).map(Slot::empty).collect(),
            written: 0,
            mark: 0,
            final_seen: false,
            applied_done: 0,
            commands_by_epoch: std::collections::HashMap::new(),
            applied_epochs: Vec::new(),
            tally: Tally {
                wake: hist(),
                lat: hist(),
                s2c: hist(),
                comp: hist(),
                c2p: hist(),
                rows: 0,
                lost: 0,
                misses: 0,
                rejected: 0,
                skipped: 0,
                skipped_ranges: Vec::new(),
                last_label: ControllerLabel {
                    kind: first,
                    epoch: 1,
                },
                last_gains: [0.0; 9],
                last_tau: None,
                swaps: Vec::new(),
            },
        }
    }

    fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The slot of tick `k`, emptied for it if it held an older tick; `None` outside the
    /// window (already written, or too far ahead: such a sample is lost).
    fn slot_mut(&mut self, k: u64) -> Option<&mut Slot> {
        if k < self.written || k >= self.written + WINDOW || k >= self.ticks {
            return None;
        }
        let slot = &mut self.slots[(k % WINDOW) as usize];
        if slot.k != k {
            *slot = Slot::empty(k);
        }
        Some(slot)
    }

    /// What is held of tick `k`.
    fn slot(&self, k: u64) -> Option<&Slot> {
        self.slots
            .get((k % WINDOW) as usize)
            .filter(|s| s.k == k && k >= self.written)
    }

    /// The applied command of tick `k`, while the recorder still holds it.
    fn applied_at(&self, k: u64) -> Option<AppliedSample> {
        self.slot(k).and_then(|s| s.applied)
    }

    /// First tick of the current stretch of ticks applied from `epoch` or a newer one (0 if
    /// none).
    fn epoch_since(&self, epoch: u32) -> u64 {
        self.applied_epochs
            .iter()
            .rev()
            .take_while(|(_, e)| *e >= epoch)
            .last()
            .map_or(0, |(k, _)| *k)
    }

    fn state(&mut self, s: StateSample) {
        if s.is_final() {
            self.final_seen = true;
        } else if let Some(slot) = self.slot_mut(s.k) {
            slot.state = Some(s);
        }
    }

    fn reference(&mut self, r: ReferenceSample) {
        if let Some(slot) = self.slot_mut(r.k) {
            slot.reference = Some(r);
        }
    }

    fn applied(&mut self, a: AppliedSample) {
        if a.k >= self.ticks {
            return;
        }
        if let Some(slot) = self.slot_mut(a.k) {
            slot.applied = Some(a);
        }
        self.applied_done = self.applied_done.max(a.k + 1);
        if self
            .applied_epochs
            .last()
            .is_none_or(|(_, e)| *e != a.epoch)
        {
            self.applied_epochs.push((a.k, a.epoch));
        }
    }

    fn command(&mut self, c: CommandSample) {
        *self.commands_by_epoch.entry(c.epoch).or_insert(0) += 1;
        let Some(slot) = self.slot_mut(c.k) else {
            return;
        };
        let slots = &mut slot.commands;
        let cmd = CommandSlot {
            epoch: c.epoch,
            kind: c.kind,
            gains: c.gains,
            t_receive_ns: c.t_receive_ns,
            t_publish_ns: c.t_publish_ns,
        };
        // Two instances may command the same tick around a swap; keep both.
        match slots
            .iter_mut()
            .find(|s| s.is_none_or(|s| s.epoch == c.epoch))
        {
            Some(s) => *s = Some(cmd),
            None => slots[1] = Some(cmd),
        }
    }

    fn complete(&self) -> bool {
        self.applied_done >= self.ticks() && self.final_seen
    }

    /// Writes the ticks whose applied command came before the previous drain and
    /// [`SETTLE_TICKS`] before the newest (all their samples have arrived by now).
    fn flush(
        &mut self,
        ctx: &RecordContext<'_>,
        sink: &mut dyn FnMut(&TickRecord) -> Result<()>,
    ) -> Result<()> {
        let upto = self
            .mark
            .min(self.applied_done.saturating_sub(SETTLE_TICKS));
        self.mark = self.applied_done;
        self.write_until(upto, ctx, sink)
    }

    /// Writes (or counts as lost) every tick below `upto`.
    fn write_until(
        &mut self,
        upto: u64,
        ctx: &RecordContext<'_>,
        sink: &mut dyn FnMut(&TickRecord) -> Result<()>,
    ) -> Result<()> {
        while self.written < upto {
            let k = self.written;
            let slot = self.slot(k).copied().unwrap_or(Slot::empty(k));
            self.written += 1;
            if let Some(r) = self.tally.add(&slot, ctx) {
                sink(&r)?;
            }
        }
        Ok(())
    }
}

/// What turning samples into rows needs from the supervisor.
struct RecordContext<'a> {
    scenario: &'a Scenario,
    epochs: &'a [Epoch],
    lockstep: bool,
    t0: u64,
}

impl Tally {
    /// Adds one tick; its row, unless a sample of it was lost.
    fn add(&mut self, slot: &Slot, ctx: &RecordContext<'_>) -> Option<TickRecord> {
        let s = ctx.scenario;
        let k = slot.k;
        let (Some(st), Some(r), Some(a)) = (slot.state, slot.reference, slot.applied) else {
            self.lost += [
                slot.state.is_none(),
                slot.reference.is_none(),
                slot.applied.is_none(),
            ]
            .iter()
            .filter(|m| **m)
            .count() as u64;
            return None;
        };
        match a.status {
            AppliedSample::STATUS_FAILSAFE_DEADLINE_MISS => self.misses += 1,
            AppliedSample::STATUS_FAILSAFE_REJECTED => self.rejected += 1,
            AppliedSample::STATUS_SKIPPED => {
                self.skipped += 1;
                let n = self.skipped_ranges.len();
                match self.skipped_ranges.last_mut() {
                    Some(r) if r[1] + 1 == k => r[1] = k,
                    _ if n < MAX_SKIPPED_RANGES => self.skipped_ranges.push([k, k]),
                    _ => {} // counted in `skipped` only
                }
            }
            _ => {}
        }
        if a.status == AppliedSample::STATUS_APPLIED {
            match slot.commands.iter().flatten().find(|c| c.epoch == a.epoch) {
                Some(c) => {
                    self.last_gains = c.gains;
                    let label = ControllerLabel {
                        kind: kind_from_wire(c.kind).unwrap_or(self.last_label.kind),
                        epoch: c.epoch,
                    };
                    let origin = ctx
                        .epochs
                        .iter()
                        .find(|e| e.epoch == c.epoch)
                        .map(|e| e.origin);
                    if label.epoch != self.last_label.epoch && origin == Some(Origin::Swap) {
                        let jump = self.last_tau.map_or(0.0, |p| {
                            (0..3).map(|i| (a.tau[i] - p[i]).abs()).fold(0.0, f64::max)
                        });
                        self.swaps.push(SwapRecord {
                            tick: k,
                            from: self.last_label.to_string(),
                            to: label.to_string(),
                            command_jump: jump,
                        });
                    }
                    self.last_label = label;
                    let _ = self
                        .s2c
                        .record(c.t_receive_ns.saturating_sub(a.t_state_publish_ns));
                    let _ = self
                        .comp
                        .record(c.t_publish_ns.saturating_sub(c.t_receive_ns));
                    let _ = self
                        .c2p
                        .record(a.t_command_ns.saturating_sub(c.t_publish_ns));
                }
                None => self.lost += 1,
            }
            let _ = self
                .lat
                .record(a.t_command_ns.saturating_sub(a.t_state_publish_ns));
        }
        if !ctx.lockstep {
            let period_ns = (s.dt * 1e9).round() as u64;
            let _ = self
                .wake
                .record(a.t_wake_ns.saturating_sub(ctx.t0 + a.k * period_ns));
        }
        self.last_tau = Some(a.tau);
        self.rows += 1;
        Some(TickRecord::new(
            k,
            s.time_of(k),
            st.eta,
            st.nu,
            r.eta_ref,
            a.tau,
            self.last_gains,
            self.last_label,
        ))
    }
}

/// How a controller epoch came to be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Origin {
    /// Epoch 1.
    Initial,
    /// A scheduled or requested swap.
    Swap,
    /// A restart after the previous instance failed.
    Restart,
}

/// One controller epoch of the run.
#[derive(Debug, Clone)]
struct Epoch {
    epoch: u32,
    kind: ControllerKind,
    origin: Origin,
    /// Settings a restart keeps: another binary (`asv swap --bin`) and another scenario file
    /// for its settings (`asv swap --scenario`).
    launch: Launch,
}

/// How a controller instance was started, so that its replacement is started the same way.
#[derive(Debug, Clone, Default, PartialEq)]
struct Launch {
    bin: Option<PathBuf>,
    scenario: Option<String>,
}

/// A controller started but not yet active.
#[derive(Debug, Clone)]
struct Pending {
    epoch: u32,
    /// When it was started (for the time-out).
    started_ns: u64,
    /// ACTIVATE_EPOCH has been sent.
    activated: bool,
    /// The `asv swap` request to answer, if any.
    request: Option<u64>,
}

/// Shadow commands a swapped-in controller must have sent before it is activated.
const SHADOW_TICKS_BEFORE_SWAP: u64 = 20;

/// When each process last showed it is alive (CLOCK_MONOTONIC ns): a controller epoch by a
/// command or a heartbeat, the plant by a tick or a heartbeat. A controller is only blamed
/// for silence while the plant is running and asking.
#[derive(Debug, Default)]
struct Liveness {
    controllers: std::collections::HashMap<u32, u64>,
    plant: u64,
}

impl Liveness {
    fn controller(&mut self, epoch: u32, now: u64) {
        self.controllers.insert(epoch, now);
    }

    /// A ready sample or heartbeat.
    fn ready(&mut self, r: &ReadySample, now: u64) {
        match r.process {
            ReadySample::CONTROLLER => self.controller(r.epoch, now),
            ReadySample::PLANT => self.plant = now,
            _ => {}
        }
    }

    /// Silence is measured from `t0` (tick 0) on, not from the start-up.
    fn start_at(&mut self, t0: u64) {
        for t in self.controllers.values_mut() {
            *t = (*t).max(t0);
        }
        self.plant = self.plant.max(t0);
    }

    /// How long controller `epoch` has been silent at `now`.
    fn controller_silent_ns(&self, epoch: u32, now: u64) -> u64 {
        now.saturating_sub(self.controllers.get(&epoch).copied().unwrap_or(0))
    }

    /// How long the plant has been silent at `now`.
    fn plant_silent_ns(&self, now: u64) -> u64 {
        now.saturating_sub(self.plant)
    }
}

/// Consecutive rejected commands (non-finite or out of range) after which a live controller
/// is declared failed and replaced. Deadline misses alone never are: a controller that is
/// merely late is counted, and only one that is silent for `realtime.hang_timeout` is hung.
const REJECTED_TICKS_BEFORE_RESTART: u64 = 5;

/// The run's processes and iceoryx2 files; dropping it stops every child and removes the
/// files, whatever path the supervisor leaves by.
struct RunGuard {
    prefix: String,
    children: Vec<Child>,
    registry: Option<PathBuf>,
}

impl RunGuard {
    fn stop_all(&mut self, grace: Duration) {
        for c in &mut self.children {
            c.sample_memory();
        }
        for c in &mut self.children {
            c.stop(grace);
        }
    }
}

impl Drop for RunGuard {
    fn drop(&mut self) {
        self.stop_all(Duration::from_millis(200));
        if let Some(r) = &self.registry {
            let _ = std::fs::remove_file(r);
        }
        if let Err(e) = asv_ipc::cleanup_dead_nodes(&self.prefix) {
            tracing::debug!("dead-node cleanup: {e}");
        }
        match asv_ipc::remove_prefix_files(&self.prefix) {
            Ok(n) => tracing::debug!(prefix = %self.prefix, files = n, "removed the run's files"),
            Err(e) => {
                tracing::warn!(prefix = %self.prefix, "could not remove the run's files: {e}")
            }
        }
    }
}

/// Runs the loop across processes, keeping no rows (benchmarks want only the timing).
pub fn run(opts: &RunOptions) -> Result<RunReport> {
    run_into(opts, &mut |_| Ok(()))
}

/// Runs the loop across processes and hands every complete tick's row to `sink` as it is
/// recorded (in tick order, a bounded window behind the loop). An error of `sink` ends the run.
pub fn run_into(
    opts: &RunOptions,
    sink: &mut dyn FnMut(&TickRecord) -> Result<()>,
) -> Result<RunReport> {
    let prefix = asv_ipc::unique_prefix("asv");
    let mut guard = RunGuard {
        prefix: prefix.clone(),
        children: Vec::new(),
        registry: None,
    };
    let report = {
        let session = Session::open(&prefix, "supervisor").context("joining the run")?;
        let mut sup = Supervisor::new(opts, &prefix, &session, &mut guard)?;
        sup.supervise(sink)
    };
    drop(guard);
    report
}

/// The supervisor of one run.
struct Supervisor<'a> {
    opts: &'a RunOptions,
    prefix: &'a str,
    session: &'a Session,
    guard: &'a mut RunGuard,
    common: Vec<String>,
    epochs: Vec<Epoch>,
    pending: Option<Pending>,
    restarts: Vec<RestartRecord>,
    policy: Restarts,
    ready: Vec<ReadySample>,
    /// When each controller epoch last showed it is alive (a command or a heartbeat).
    alive: Liveness,
    tx_control: asv_ipc::Sender<ControlSample>,
    rx_ready: asv_ipc::Receiver<ReadySample>,
    rx_swap: asv_ipc::Poller<SwapRequest>,
    tx_swap: asv_ipc::Sender<SwapReply>,
    /// Tick 0's absolute time, once started.
    t0: Option<u64>,
}

impl<'a> Supervisor<'a> {
    fn new(
        opts: &'a RunOptions,
        prefix: &'a str,
        session: &'a Session,
        guard: &'a mut RunGuard,
    ) -> Result<Self> {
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
        Ok(Self {
            opts,
            prefix,
            session,
            guard,
            common,
            epochs: Vec::new(),
            pending: None,
            restarts: Vec::new(),
            policy: Restarts::new(
                s.realtime.max_restarts,
                Duration::from_secs_f64(s.realtime.restart_window),
            ),
            ready: Vec::new(),
            alive: Liveness::default(),
            tx_control: session.sender::<ControlSample>()?,
            rx_ready: session.receiver::<ReadySample>()?,
            rx_swap: session.poller::<SwapRequest>(16)?,
            tx_swap: session.sender::<SwapReply>()?,
            t0: None,
        })
    }

    fn args(&self, extra: &[String]) -> Vec<String> {
        let mut a = self.common.clone();
        a.extend(extra.iter().cloned());
        a
    }

    fn spawn_controller(
        &mut self,
        kind: ControllerKind,
        origin: Origin,
        extra: &[String],
        launch: Launch,
    ) -> Result<u32> {
        let epoch = self.epochs.last().map_or(1, |e| e.epoch + 1);
        let mut a = vec![
            "--epoch".to_string(),
            epoch.to_string(),
            "--kind".to_string(),
            kind.name().to_string(),
        ];
        a.extend(extra.iter().cloned());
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

    fn spawn_reference(&mut self) -> Result<()> {
        let args = self.args(&[]);
        let child = children::spawn(&self.opts.bin_dir, Role::Reference, 0, &args)?;
        self.guard.children.push(child);
        Ok(())
    }

    fn supervise(&mut self, sink: &mut dyn FnMut(&TickRecord) -> Result<()>) -> Result<RunReport> {
        let opts = self.opts;
        let s = &opts.scenario;
        let ticks = s.ticks();
        let session = self.session;
        // The recorder polls on its own timer: pollers, so the loop never pays a wake-up for it.
        let rx_state = session.poller::<StateSample>(RECORDER_BUFFER)?;
        let rx_ref = session.poller::<ReferenceSample>(RECORDER_BUFFER)?;
        let rx_cmd = session.poller::<CommandSample>(RECORDER_BUFFER)?;
        let rx_applied = session.poller::<AppliedSample>(RECORDER_BUFFER)?;

        // Epoch 1, then one standby per scheduled swap; the plant knows the switch ticks.
        let swaps = s.swaps_in_run();
        let fault: Vec<String> = opts
            .fault
            .iter()
            .flat_map(|f| ["--fault".to_string(), f.clone()])
            .collect();
        self.spawn_controller(opts.controller, Origin::Initial, &fault, Launch::default())?;
        let mut plant_args = vec![
            "--epoch".to_string(),
            "1".into(),
            "--kind".into(),
            opts.controller.name().into(),
        ];
        for sw in &swaps {
            let e = self.spawn_controller(
                sw.kind,
                Origin::Swap,
                &["--activate-at".to_string(), sw.tick.to_string()],
                Launch::default(),
            )?;
            plant_args.extend(["--switch".to_string(), format!("{}={e}", sw.tick)]);
        }
        let args = self.args(&plant_args);
        self.guard
            .children
            .push(children::spawn(&opts.bin_dir, Role::Plant, 0, &args)?);
        self.spawn_reference()?;
        self.wait_ready()?;
        self.guard.registry = registry::register(self.prefix, &opts.scenario, opts.controller)
            .map_err(|e| tracing::warn!("not listed by asv status: {e}"))
            .ok();

        let t0 = monotonic_ns() + 20_000_000;
        self.tx_control.send(ControlSample::start(t0))?;
        self.t0 = Some(t0);
        self.alive.start_at(t0);
        tracing::info!(prefix = %self.prefix, ticks, lockstep = opts.lockstep, "tick 0 starts");
        if opts.progress {
            eprintln!(
                "asv run: session {} (asv swap KIND --run {})",
                self.prefix, self.prefix
            );
        }

        let progress = opts.progress.then(|| {
            let pb = indicatif::ProgressBar::new(ticks);
            pb.set_style(
                indicatif::ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:30}] {pos}/{len} ticks {msg}",
                )
                .expect("static template is valid")
                .progress_chars("=> "),
            );
            pb
        });

        let mut rec = Recorder::new(ticks, opts.controller);
        let mut wake = Histogram::<u64>::new(3).expect("3 significant digits is valid");
        let mut misses = 0u64;
        let mut rejected_run = 0u64; // consecutive rejected commands of the active epoch
                                     // Whether the plant is asking for a command nobody gave: a deadline miss since the
                                     // last applied command, or a state newer than the last applied tick (lockstep waits).
        let mut unanswered_misses = 0u64;
        let mut newest_state: Option<u64> = None;
        // Ticks the plant skipped since the last report: (first, last, count).
        let mut skipped: Option<(u64, u64, u64)> = None;
        let mut failure = None;
        let mut next_report = monotonic_ns() + 1_000_000_000;
        let mut seen_applied = 0u64;
        let hang_timeout_ns = (s.realtime.hang_timeout * 1e9) as u64;
        let mut active_epoch = 1u32;
        let period_ns = (s.dt * 1e9).round() as u64;
        // Drain often enough that the 4096-sample buffers never overflow (lockstep runs at
        // >100k ticks/s) and faults are seen within a tick in realtime.
        let poll = if opts.lockstep {
            Duration::from_millis(2)
        } else {
            Duration::from_millis(10)
        };
        loop {
            rx_state.drain(&mut |v| {
                if !v.is_final() && !v.is_skipped() {
                    newest_state = newest_state.max(Some(v.k));
                }
                rec.state(v)
            })?;
            rx_ref.drain(&mut |v| rec.reference(v))?;
            let now = monotonic_ns();
            let alive = &mut self.alive;
            rx_cmd.drain(&mut |v| {
                alive.controller(v.epoch, now);
                rec.command(v)
            })?;
            let mut plant_ticked = false;
            rx_applied.drain(&mut |v| {
                plant_ticked = true;
                rec.applied(v)
            })?;
            if plant_ticked {
                self.alive.plant = now;
            }
            while seen_applied < rec.applied_done {
                if let Some(a) = rec.applied_at(seen_applied) {
                    if !opts.lockstep {
                        let _ = wake.record(a.t_wake_ns.saturating_sub(t0 + a.k * period_ns));
                    }
                    match a.status {
                        AppliedSample::STATUS_FAILSAFE_DEADLINE_MISS => {
                            misses += 1;
                            unanswered_misses += 1;
                        }
                        AppliedSample::STATUS_FAILSAFE_REJECTED => rejected_run += 1,
                        AppliedSample::STATUS_APPLIED => {
                            rejected_run = 0;
                            unanswered_misses = 0;
                            active_epoch = active_epoch.max(a.epoch);
                        }
                        _ => {}
                    }
                    if a.status == AppliedSample::STATUS_SKIPPED {
                        let (first, last, n) = skipped.get_or_insert((a.k, a.k, 0));
                        *first = (*first).min(a.k);
                        *last = (*last).max(a.k);
                        *n += 1;
                    }
                }
                seen_applied += 1;
            }
            let ctx = RecordContext {
                scenario: s,
                epochs: &self.epochs,
                lockstep: opts.lockstep,
                t0,
            };
            rec.flush(&ctx, sink)?;
            if rec.complete() {
                break;
            }
            if termination_requested() {
                failure = Some("interrupted (SIGINT/SIGTERM)".to_string());
                break;
            }
            let tick = rec.applied_done;
            // Late joiners (swap, restart) get START from the control history.
            self.tx_control.update_connections()?;
            self.collect_ready()?;
            self.advance_pending(&rec, active_epoch)?;
            self.serve_swap_requests(tick)?;
            if let Some(f) = self.check_children(tick, active_epoch)? {
                // Collect what is still in flight before declaring the failure.
                std::thread::sleep(Duration::from_millis(20));
                rx_state.drain(&mut |v| rec.state(v))?;
                rx_ref.drain(&mut |v| rec.reference(v))?;
                rx_cmd.drain(&mut |v| rec.command(v))?;
                rx_applied.drain(&mut |v| rec.applied(v))?;
                if !rec.complete() {
                    failure = Some(f);
                }
                break;
            }
            // A live controller that no longer commands: hung (silent: no command and no
            // heartbeat for the hang timeout), or emitting garbage. Heartbeats were read by
            // `collect_ready` above.
            let now = monotonic_ns();
            let silent_ns = self.alive.controller_silent_ns(active_epoch, now);
            // Silent while nobody asks it anything (the plant is stopped, or skips ticks) is
            // not hung: the plant must be waiting for it.
            let asked = unanswered_misses > 0 || newest_state.is_some_and(|k| k >= seen_applied);
            // A stopped plant (SIGSTOP) can hold its peers up inside iceoryx2: it must have
            // shown life (ticked, or a heartbeat while it waits) within half the timeout.
            let plant_running = self.alive.plant_silent_ns(now) < hang_timeout_ns / 2;
            let hung = silent_ns > hang_timeout_ns && asked && plant_running;
            if self.pending.is_none() && (hung || rejected_run >= REJECTED_TICKS_BEFORE_RESTART) {
                let reason = if hung {
                    format!(
                        "no command and no heartbeat for {} ms (hung; realtime.hang_timeout {} s)",
                        silent_ns / 1_000_000,
                        s.realtime.hang_timeout
                    )
                } else {
                    format!(
                        "{rejected_run} commands in a row rejected (non-finite or out of range)"
                    )
                };
                if let Some(f) = self.replace_controller(active_epoch, tick, &reason, true)? {
                    failure = Some(f);
                    break;
                }
                rejected_run = 0;
                unanswered_misses = 0;
            }
            let now = monotonic_ns();
            if now >= next_report {
                next_report = now + 1_000_000_000;
                // One warning a second at most: stderr may be a pipe nobody drains quickly.
                if let Some((first, last, n)) = skipped.take() {
                    tracing::warn!(
                        "the plant fell behind its schedule (stopped, or starved of CPU): skipped {n} ticks between {first} and {last} under the failsafe"
                    );
                }
                for c in &mut self.guard.children {
                    c.sample_memory();
                }
                if let Some(pb) = &progress {
                    pb.set_position(rec.applied_done);
                    let p99 = if wake.is_empty() {
                        0.0
                    } else {
                        wake.value_at_quantile(0.99) as f64 / 1e3
                    };
                    let label = self
                        .epochs
                        .iter()
                        .find(|e| e.epoch == active_epoch)
                        .map_or(String::new(), |e| format!("{}#{}", e.kind, e.epoch));
                    pb.set_message(format!("{label}, wake p99 {p99:.0} µs, misses {misses}"));
                }
            }
            std::thread::sleep(poll);
        }
        let t_end = monotonic_ns();
        if let Some(pb) = progress {
            pb.finish_and_clear();
        }
        // Ask everyone to stop; those still waiting for a tick exit at once.
        let _ = self.tx_control.send(ControlSample::stop(u64::MAX));
        // After a complete run the children are already leaving (they saw the final state);
        // after Ctrl-C or a failure, those blocked on a peer get SIGTERM soon.
        let grace = if failure.is_some() {
            Duration::from_millis(150)
        } else {
            Duration::from_secs(1)
        };
        self.guard.stop_all(grace);
        for c in &mut self.guard.children {
            if let (Some(exit), Role::Plant) = (c.exit, c.role) {
                if failure.is_none() && exit != children::Exit::Code(0) {
                    failure = Some(format!("the plant ended with {exit}"));
                }
            }
        }
        assemble(self, &mut rec, sink, t_end, failure)
    }

    /// Waits until plant, reference and every controller started so far have said "ready".
    fn wait_ready(&mut self) -> Result<()> {
        let give_up = monotonic_ns() + 20_000_000_000;
        loop {
            self.collect_ready()?;
            let has = |p: u32, e: u32| self.ready.iter().any(|r| r.process == p && r.epoch == e);
            if has(ReadySample::PLANT, 0)
                && has(ReadySample::REFERENCE, 0)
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
                    "the loop processes did not become ready within 20 s"
                ));
            }
            if let Some(r) = self.rx_ready.recv_until_ns(monotonic_ns() + 20_000_000)? {
                note_ready(&mut self.ready, &mut self.alive, r, monotonic_ns());
            }
        }
    }

    fn collect_ready(&mut self) -> Result<()> {
        let ready = &mut self.ready;
        let alive = &mut self.alive;
        let now = monotonic_ns();
        self.rx_ready
            .drain(&mut |r| note_ready(ready, alive, r, now))?;
        Ok(())
    }

    /// Activates a started controller once it is ready; answers its swap request once the
    /// plant applies its commands (or gives up after 10 s).
    fn advance_pending(&mut self, rec: &Recorder, active_epoch: u32) -> Result<()> {
        let Some(p) = self.pending.clone() else {
            return Ok(());
        };
        let ready = self
            .ready
            .iter()
            .any(|r| r.process == ReadySample::CONTROLLER && r.epoch == p.epoch);
        // A swapped-in controller shadows the active one first (realtime): activate it once
        // its commands have been arriving for a while, so every connection to it is up and
        // warm when it takes over. A restart (nobody is commanding) goes at once.
        let warm = self.opts.lockstep
            || p.request.is_none()
            || rec.commands_by_epoch.get(&p.epoch).copied().unwrap_or(0)
                >= SHADOW_TICKS_BEFORE_SWAP;
        if ready && warm && !p.activated {
            self.tx_control
                .send(ControlSample::activate_epoch(p.epoch, 0))?;
            if let Some(pp) = &mut self.pending {
                pp.activated = true;
            }
        }
        if active_epoch >= p.epoch {
            let tick = rec.epoch_since(p.epoch);
            if let Some(id) = p.request {
                let kind = self
                    .epochs
                    .iter()
                    .find(|e| e.epoch == p.epoch)
                    .map(|e| e.kind);
                let msg = format!(
                    "{}#{} active from tick {tick}",
                    kind.map_or("?", |k| k.name()),
                    p.epoch
                );
                self.reply(id, 0, p.epoch, tick, &msg)?;
            }
            // `asv status` names the instance in command, after swaps and restarts alike.
            let kind = self
                .epochs
                .iter()
                .find(|e| e.epoch == p.epoch)
                .map(|e| e.kind);
            if let (Some(path), Some(kind)) = (&self.guard.registry, kind) {
                let _ = registry::update_controller(path, &format!("{kind}#{}", p.epoch));
            }
            self.pending = None;
        } else if monotonic_ns() > p.started_ns + 10_000_000_000 {
            if let Some(id) = p.request {
                self.reply(
                    id,
                    1,
                    p.epoch,
                    0,
                    "the new controller did not become ready within 10 s",
                )?;
            }
            if let Some(c) = self
                .guard
                .children
                .iter_mut()
                .find(|c| c.role == Role::Controller && c.epoch == p.epoch)
            {
                c.signal(libc::SIGKILL);
            }
            self.pending = None;
        }
        Ok(())
    }

    fn reply(&self, id: u64, status: u32, epoch: u32, tick: u64, message: &str) -> Result<()> {
        let mut r = SwapReply {
            id,
            status,
            epoch,
            tick,
            ..SwapReply::default()
        };
        let bytes = message.as_bytes();
        let n = bytes.len().min(r.message.len());
        r.message[..n].copy_from_slice(&bytes[..n]);
        r.message_len = n as u32;
        self.tx_swap.send(r)?;
        Ok(())
    }

    /// Starts a standby controller for each `asv swap` request.
    fn serve_swap_requests(&mut self, tick: u64) -> Result<()> {
        let mut requests = Vec::new();
        self.rx_swap.drain(&mut |r| requests.push(r))?;
        for r in requests {
            // Every request is checked first, whatever else is going on.
            let (kind, launch) = match crate::swap::check_request(&r) {
                Ok(c) => (
                    c.kind,
                    Launch {
                        bin: c.bin,
                        scenario: c.scenario,
                    },
                ),
                Err(why) => {
                    self.reply(r.id, 1, 0, 0, &why)?;
                    continue;
                }
            };
            if let Some(file) = &launch.scenario {
                if let Err(why) = compatible_settings(&self.opts.scenario, Path::new(file)) {
                    self.reply(r.id, 1, 0, 0, &why)?;
                    continue;
                }
            }
            if self.pending.is_some() {
                self.reply(
                    r.id,
                    1,
                    0,
                    0,
                    "another swap or restart is in progress; try again",
                )?;
                continue;
            }
            let spawned = self.spawn_controller(kind, Origin::Swap, &[], launch);
            match spawned {
                Ok(epoch) => {
                    tracing::info!(tick, epoch, %kind, "swap requested");
                    self.pending = Some(Pending {
                        epoch,
                        started_ns: monotonic_ns(),
                        activated: false,
                        request: Some(r.id),
                    });
                }
                Err(e) => self.reply(r.id, 1, 0, 0, &format!("cannot start it: {e:#}"))?,
            }
        }
        Ok(())
    }

    /// Kills (if `kill`) and replaces the controller of `epoch`: bounded retries with
    /// back-off. Returns a failure when the retries are used up.
    fn replace_controller(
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
                c.stop(Duration::from_millis(500));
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
        let (kind, launch) = self
            .epochs
            .iter()
            .find(|e| e.epoch == epoch)
            .map_or((self.opts.controller, Launch::default()), |e| {
                (e.kind, e.launch.clone())
            });
        let new = self.spawn_controller(kind, Origin::Restart, &[], launch)?;
        self.pending = Some(Pending {
            epoch: new,
            started_ns: monotonic_ns(),
            activated: false,
            request: None,
        });
        Ok(None)
    }

    /// Reaps children; restarts a failed controller or reference; a description of the
    /// failure if the run cannot go on.
    fn check_children(&mut self, tick: u64, active_epoch: u32) -> Result<Option<String>> {
        let mut dead_controller = None;
        let mut dead_reference = None;
        for c in &mut self.guard.children {
            let was_running = c.exit.is_none();
            let Some(exit) = c.poll() else { continue };
            if !was_running {
                continue; // reaped before
            }
            match c.role {
                Role::Plant => {
                    if exit != children::Exit::Code(0) {
                        return Ok(Some(format!("plant (pid {}) ended with {exit}", c.pid)));
                    }
                }
                Role::Reference => {
                    if exit != children::Exit::Code(0) {
                        dead_reference = Some(exit);
                    }
                }
                Role::Controller => {
                    // Exit code 0: superseded by a newer epoch, or the run is over. A live but
                    // useless controller is caught by the failsafe count instead.
                    let newest = self.epochs.iter().map(|e| e.epoch).max().unwrap_or(1);
                    if exit != children::Exit::Code(0)
                        && (c.epoch >= active_epoch || c.epoch == newest)
                    {
                        dead_controller = Some((c.epoch, exit));
                    }
                }
            }
        }
        if let Some(exit) = dead_reference {
            self.restarts.push(RestartRecord {
                tick,
                process: "reference".into(),
                reason: format!("ended with {exit}"),
            });
            match self.policy.reference.on_failure(monotonic_ns()) {
                Ok(backoff) => std::thread::sleep(backoff),
                Err(limit) => {
                    return Ok(Some(format!(
                        "reference generator ended with {exit}; not restarted: {limit}"
                    )))
                }
            }
            let _ = self.session.cleanup_dead_nodes();
            self.spawn_reference()?;
        }
        if let Some((epoch, exit)) = dead_controller {
            if self.pending.as_ref().is_some_and(|p| p.epoch == epoch) {
                let p = self.pending.take();
                if let Some(id) = p.and_then(|p| p.request) {
                    self.reply(
                        id,
                        1,
                        epoch,
                        0,
                        &format!("the new controller ended with {exit}"),
                    )?;
                    return Ok(None);
                }
            }
            if epoch >= active_epoch {
                return self.replace_controller(epoch, tick, &format!("ended with {exit}"), false);
            }
        }
        Ok(None)
    }
}

/// A ready sample or heartbeat: who is ready, and a sign of life of a controller epoch.
fn note_ready(ready: &mut Vec<ReadySample>, alive: &mut Liveness, r: ReadySample, now: u64) {
    alive.ready(&r, now);
    if !ready.contains(&r) {
        ready.push(r);
    }
}

/// Whether a controller may take its settings from `file` in this run: it must be a valid
/// scenario whose tick (`simulation.dt`) is the run's, since the loop's schedule cannot change.
fn compatible_settings(run: &crate::scenario::Scenario, file: &Path) -> Result<(), String> {
    let other = crate::scenario::Scenario::load(file).map_err(|e| e.to_string())?;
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

/// Writes the ticks still held and builds the timing report from what was received.
fn assemble(
    sup: &Supervisor<'_>,
    rec: &mut Recorder,
    sink: &mut dyn FnMut(&TickRecord) -> Result<()>,
    t_end: u64,
    failure: Option<String>,
) -> Result<RunReport> {
    let opts = sup.opts;
    let t0 = sup.t0.unwrap_or(t_end);
    let ctx = RecordContext {
        scenario: &opts.scenario,
        epochs: &sup.epochs,
        lockstep: opts.lockstep,
        t0,
    };
    rec.write_until(rec.applied_done.min(rec.ticks()), &ctx, sink)?;
    let tally = &rec.tally;
    let mut memory = Memory {
        supervisor: children::peak_rss_kib(std::process::id() as i32).unwrap_or(0),
        ..Memory::default()
    };
    for c in &sup.guard.children {
        let slot = match c.role {
            Role::Plant => &mut memory.plant,
            Role::Controller => &mut memory.controller,
            Role::Reference => &mut memory.reference,
        };
        *slot = (*slot).max(c.max_rss_kib);
    }
    let wall = t_end.saturating_sub(t0) as f64 / 1e9;
    let timing = Timing {
        mode: if opts.lockstep {
            Mode::Lockstep
        } else {
            Mode::Realtime
        },
        complete: failure.is_none(),
        ticks: tally.rows,
        deadline_misses: tally.misses,
        lost_samples: tally.lost,
        rejected_commands: tally.rejected,
        skipped_ticks: tally.skipped,
        skipped_ranges: tally.skipped_ranges.clone(),
        wake_lateness_us: LatencyStats::from_ns(&tally.wake),
        loop_latency_us: LatencyStats::from_ns(&tally.lat),
        swaps: tally.swaps.clone(),
        restarts: sup.restarts.clone(),
        breakdown_us: Breakdown {
            state_to_controller: LatencyStats::from_ns(&tally.s2c),
            controller_compute: LatencyStats::from_ns(&tally.comp),
            command_to_plant: LatencyStats::from_ns(&tally.c2p),
        },
        memory_kib: memory,
        wall_time_s: wall,
        ticks_per_second: if wall > 0.0 {
            tally.rows as f64 / wall
        } else {
            0.0
        },
        rt_priority: opts.rt_priority,
    };
    Ok(RunReport {
        prefix: sup.prefix.to_string(),
        ticks: tally.rows,
        timing,
        failure,
    })
}

/// A short human summary of the timing.
pub fn timing_table(t: &Timing) -> String {
    let row = |name: &str, l: &LatencyStats| {
        format!(
            "{name:<22}{:>9}{:>9.1}{:>9.1}{:>9.1}{:>9.1}{:>10.1}\n",
            l.samples, l.p50, l.p90, l.p99, l.p999, l.max
        )
    };
    let mut s = format!(
        "{} run: {} ticks in {:.2} s ({:.0} ticks/s), deadline misses {}, skipped ticks {}, lost samples {}, rejected commands {}\n",
        t.mode, t.ticks, t.wall_time_s, t.ticks_per_second, t.deadline_misses, t.skipped_ticks, t.lost_samples, t.rejected_commands
    );
    s.push_str(&format!(
        "{:<22}{:>9}{:>9}{:>9}{:>9}{:>9}{:>10}\n",
        "latency [µs]", "samples", "p50", "p90", "p99", "p99.9", "max"
    ));
    if t.wake_lateness_us.samples > 0 {
        s.push_str(&row("wake-up lateness", &t.wake_lateness_us));
    }
    s.push_str(&row("loop (state→cmd)", &t.loop_latency_us));
    s.push_str(&row(
        "  state→controller",
        &t.breakdown_us.state_to_controller,
    ));
    s.push_str(&row(
        "  controller compute",
        &t.breakdown_us.controller_compute,
    ));
    s.push_str(&row("  command→plant", &t.breakdown_us.command_to_plant));
    let m = &t.memory_kib;
    s.push_str(&format!(
        "peak RSS [KiB]: plant {}, controller {}, reference {}, supervisor {}\n",
        m.plant, m.controller, m.reference, m.supervisor
    ));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(seconds: f64) -> Scenario {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/circular.toml");
        Scenario::load(&path)
            .expect("the shipped scenario loads")
            .with_duration(seconds)
            .expect("a valid duration")
    }

    /// Feeds every sample of ticks `ks` as the loop processes publish them.
    fn feed(rec: &mut Recorder, ks: std::ops::Range<u64>) {
        for k in ks {
            let f = k as f64;
            rec.state(StateSample {
                k,
                eta: [f, 0.0, 0.0],
                ..StateSample::default()
            });
            rec.reference(ReferenceSample {
                k,
                eta_ref: [f + 1.0, 0.0, 0.0],
                ..ReferenceSample::default()
            });
            rec.command(CommandSample {
                k,
                epoch: 1,
                gains: [f; 9],
                ..CommandSample::default()
            });
            rec.applied(AppliedSample {
                k,
                epoch: 1,
                status: AppliedSample::STATUS_APPLIED,
                tau: [f, 0.0, 0.0],
                ..AppliedSample::default()
            });
        }
    }

    #[test]
    fn a_run_longer_than_the_window_is_written_in_order_in_bounded_memory() {
        let s = scenario(500.0); // 50,000 ticks, three times the window
        let ticks = s.ticks();
        let mut rec = Recorder::new(ticks, ControllerKind::Pid);
        let ctx = RecordContext {
            scenario: &s,
            epochs: &[],
            lockstep: true,
            t0: 0,
        };
        let mut written = Vec::new();
        let mut sink = |r: &TickRecord| {
            written.push((r.k, r.eta[0], r.gains[0], r.tau[0]));
            Ok(())
        };
        let mut k = 0;
        while k < ticks {
            let next = (k + 3000).min(ticks);
            feed(&mut rec, k..next);
            rec.flush(&ctx, &mut sink).expect("sink accepts");
            assert!(rec.applied_done - rec.written <= 2 * 3000 + SETTLE_TICKS);
            k = next;
        }
        rec.write_until(rec.applied_done, &ctx, &mut sink)
            .expect("sink accepts");
        assert_eq!(rec.slots.len() as u64, WINDOW);
        assert_eq!(rec.tally.lost, 0);
        assert_eq!(written.len() as u64, ticks);
        for (i, (k, x, gain, tau)) in written.iter().enumerate() {
            let f = i as f64;
            assert_eq!((*k, *x, *gain, *tau), (i as u64, f, f, f));
        }
    }

    #[test]
    fn a_sample_for_a_written_tick_is_dropped_and_the_gap_counted() {
        let s = scenario(20.0);
        let mut rec = Recorder::new(s.ticks(), ControllerKind::Pid);
        let ctx = RecordContext {
            scenario: &s,
            epochs: &[],
            lockstep: true,
            t0: 0,
        };
        let mut rows = 0u64;
        let mut sink = |_: &TickRecord| {
            rows += 1;
            Ok(())
        };
        feed(&mut rec, 0..10);
        rec.applied(AppliedSample {
            k: 12,
            epoch: 1,
            ..AppliedSample::default()
        });
        rec.write_until(13, &ctx, &mut sink).expect("sink accepts");
        // Ticks 10 and 11 had nothing (3 samples each), 12 only its applied command.
        assert_eq!(rec.tally.lost, 3 + 3 + 2);
        feed(&mut rec, 5..6); // too late: its tick is written
        assert!(rec.slot(5).is_none());
        assert_eq!(rows, 10);
    }
}
