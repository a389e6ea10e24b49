//! `asv run`: the multi-process loop. Starts plant, reference and controller under a fresh
//! iceoryx2 prefix, waits until all are ready, starts tick 0, records every tick (state,
//! reference, applied command) without losing one, collects the timing, and stops and cleans
//! up everything on completion, failure or Ctrl-C.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{anyhow, Context, Result};
use asv_controller::ControllerKind;
use asv_ipc::samples::{
    AppliedSample, CommandSample, ControlSample, ReadySample, ReferenceSample, StateSample,
};
use asv_ipc::{monotonic_ns, termination_requested, Session, RECORDER_BUFFER};
use hdrhistogram::Histogram;
use serde::Serialize;

use crate::children::{self, Child, Role};
use crate::record::{ControllerLabel, TickRecord};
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
}

/// Latency percentiles in µs (`timing.json`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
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
#[derive(Debug, Clone, PartialEq, Serialize)]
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
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RestartRecord {
    /// Tick at which the failure was detected.
    pub tick: u64,
    /// `plant`, `controller` or `reference`.
    pub process: String,
    /// What happened.
    pub reason: String,
}

/// Where the loop latency goes, medians in µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Breakdown {
    /// Plant publishes `state_k` → controller holds `state_k` and `ref_k`.
    pub state_to_controller: LatencyStats,
    /// Controller holds its inputs → publishes `cmd_k`.
    pub controller_compute: LatencyStats,
    /// Controller publishes `cmd_k` → plant holds it.
    pub command_to_plant: LatencyStats,
}

/// Peak resident set size per process, KiB.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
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

/// `timing.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Timing {
    /// `realtime` or `lockstep`.
    pub mode: &'static str,
    /// Ticks recorded.
    pub ticks: u64,
    /// Ticks at which the plant applied the failsafe because `cmd_k` was late.
    pub deadline_misses: u64,
    /// Samples the recorder did not receive (gaps in `k`).
    pub lost_samples: u64,
    /// Commands the plant refused (non-finite or out of range).
    pub rejected_commands: u64,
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

/// What a run produced; `failure` is set (and `records` partial) when it did not complete.
#[derive(Debug)]
pub struct RunReport {
    /// The run's iceoryx2 prefix (its id).
    pub prefix: String,
    /// One record per complete tick, in order.
    pub records: Vec<TickRecord>,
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

/// Everything received, by tick.
struct Recorder {
    states: Vec<Option<StateSample>>,
    refs: Vec<Option<ReferenceSample>>,
    applied: Vec<Option<AppliedSample>>,
    commands: Vec<[Option<CommandSlot>; 2]>,
    final_seen: bool,
    applied_done: u64,
}

impl Recorder {
    fn new(ticks: u64) -> Self {
        let n = ticks as usize;
        Self {
            states: vec![None; n],
            refs: vec![None; n],
            applied: vec![None; n],
            commands: vec![[None, None]; n],
            final_seen: false,
            applied_done: 0,
        }
    }

    fn ticks(&self) -> u64 {
        self.states.len() as u64
    }

    fn state(&mut self, s: StateSample) {
        if s.is_final() {
            self.final_seen = true;
        } else if let Some(slot) = self.states.get_mut(s.k as usize) {
            *slot = Some(s);
        }
    }

    fn reference(&mut self, r: ReferenceSample) {
        if let Some(slot) = self.refs.get_mut(r.k as usize) {
            *slot = Some(r);
        }
    }

    fn applied(&mut self, a: AppliedSample) {
        if let Some(slot) = self.applied.get_mut(a.k as usize) {
            *slot = Some(a);
            self.applied_done = self.applied_done.max(a.k + 1);
        }
    }

    fn command(&mut self, c: CommandSample) {
        let Some(slots) = self.commands.get_mut(c.k as usize) else {
            return;
        };
        let slot = CommandSlot {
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
            Some(s) => *s = Some(slot),
            None => slots[1] = Some(slot),
        }
    }

    fn complete(&self) -> bool {
        self.applied_done >= self.ticks() && self.final_seen
    }
}

/// The run's processes and iceoryx2 files; dropping it stops every child and removes the
/// files, whatever path the supervisor leaves by.
struct RunGuard {
    prefix: String,
    children: Vec<Child>,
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

    fn child(&mut self, role: Role) -> Option<&mut Child> {
        self.children.iter_mut().find(|c| c.role == role)
    }
}

impl Drop for RunGuard {
    fn drop(&mut self) {
        self.stop_all(Duration::from_millis(200));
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

/// Runs the loop across processes.
pub fn run(opts: &RunOptions) -> Result<RunReport> {
    let prefix = asv_ipc::unique_prefix("asv");
    let mut guard = RunGuard {
        prefix: prefix.clone(),
        children: Vec::new(),
    };
    let report = {
        let session = Session::open(&prefix, "supervisor").context("joining the run")?;
        supervise(opts, &prefix, &session, &mut guard)
    };
    drop(guard);
    report
}

fn supervise(
    opts: &RunOptions,
    prefix: &str,
    session: &Session,
    guard: &mut RunGuard,
) -> Result<RunReport> {
    let s = &opts.scenario;
    let ticks = s.ticks();
    // The recorder polls on its own timer: pollers, so the loop never pays a wake-up for it.
    let rx_state = session.poller::<StateSample>(RECORDER_BUFFER)?;
    let rx_ref = session.poller::<ReferenceSample>(RECORDER_BUFFER)?;
    let rx_cmd = session.poller::<CommandSample>(RECORDER_BUFFER)?;
    let rx_applied = session.poller::<AppliedSample>(RECORDER_BUFFER)?;
    let rx_ready = session.receiver::<ReadySample>()?;
    let tx_control = session.sender::<ControlSample>()?;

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
    if let Some(p) = opts.rt_priority {
        common.extend(["--rt-priority".into(), p.to_string()]);
    }
    let kind = opts.controller;
    let with = |extra: &[&str]| {
        let mut a = common.clone();
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    guard.children.push(children::spawn(
        &opts.bin_dir,
        Role::Plant,
        0,
        &with(&["--epoch", "1", "--kind", kind.name()]),
    )?);
    guard.children.push(children::spawn(
        &opts.bin_dir,
        Role::Reference,
        0,
        &with(&[]),
    )?);
    guard.children.push(children::spawn(
        &opts.bin_dir,
        Role::Controller,
        1,
        &with(&["--epoch", "1", "--kind", kind.name()]),
    )?);

    wait_ready(guard, &rx_ready)?;
    let t0 = monotonic_ns() + 20_000_000;
    tx_control.send(ControlSample::start(t0))?;
    tracing::info!(%prefix, ticks, lockstep = opts.lockstep, "tick 0 starts");

    let progress = if opts.progress {
        let pb = indicatif::ProgressBar::new(ticks);
        pb.set_style(
            indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {pos}/{len} ticks {msg}",
            )
            .expect("static template is valid")
            .progress_chars("=> "),
        );
        Some(pb)
    } else {
        None
    };

    let mut rec = Recorder::new(ticks);
    let mut wake = Histogram::<u64>::new(3).expect("3 significant digits is valid");
    let mut misses = 0u64;
    let mut failure = None;
    let mut next_report = monotonic_ns() + 1_000_000_000;
    let mut seen_applied = 0u64;
    // Drain often enough that the 4096-sample buffers never overflow (lockstep runs at
    // >100k ticks/s), rarely enough in realtime not to disturb the loop.
    let poll = if opts.lockstep {
        Duration::from_millis(2)
    } else {
        Duration::from_millis(50)
    };
    loop {
        rx_state.drain(&mut |v| rec.state(v))?;
        rx_ref.drain(&mut |v| rec.reference(v))?;
        rx_cmd.drain(&mut |v| rec.command(v))?;
        rx_applied.drain(&mut |v| rec.applied(v))?;
        // Live jitter for the progress line (the full histograms are built at the end).
        while seen_applied < rec.applied_done {
            if let Some(a) = rec.applied[seen_applied as usize] {
                if !opts.lockstep {
                    let start = t0 + a.k * (s.dt * 1e9).round() as u64;
                    let _ = wake.record(a.t_wake_ns.saturating_sub(start));
                }
                if a.status == AppliedSample::STATUS_FAILSAFE_DEADLINE_MISS {
                    misses += 1;
                }
            }
            seen_applied += 1;
        }
        if rec.complete() {
            break;
        }
        if termination_requested() {
            failure = Some("interrupted (SIGINT/SIGTERM)".to_string());
            break;
        }
        if let Some(f) = check_children(guard) {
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
        let now = monotonic_ns();
        if now >= next_report {
            next_report = now + 1_000_000_000;
            for c in &mut guard.children {
                c.sample_memory();
            }
            if let Some(pb) = &progress {
                pb.set_position(rec.applied_done);
                let p99 = if wake.is_empty() {
                    0.0
                } else {
                    wake.value_at_quantile(0.99) as f64 / 1e3
                };
                pb.set_message(format!("wake p99 {p99:.0} µs, misses {misses}"));
            }
        }
        std::thread::sleep(poll);
    }
    let t_end = monotonic_ns();
    if let Some(pb) = progress {
        pb.finish_and_clear();
    }
    // Ask everyone to stop; those still waiting for a tick exit at once.
    let _ = tx_control.send(ControlSample::stop(u64::MAX));
    guard.stop_all(Duration::from_secs(1));
    for c in &mut guard.children {
        if let (Some(exit), Role::Plant) = (c.exit, c.role) {
            if failure.is_none() && exit != children::Exit::Code(0) {
                failure = Some(format!("the plant ended with {exit}"));
            }
        }
    }
    let report = assemble(opts, prefix, &rec, t0, t_end, guard, failure);
    Ok(report)
}

/// Waits until plant, reference and the first controller have said "ready".
fn wait_ready(guard: &mut RunGuard, rx_ready: &asv_ipc::Receiver<ReadySample>) -> Result<()> {
    let give_up = monotonic_ns() + 20_000_000_000;
    let mut ready = [false; 3];
    while !ready.iter().all(|r| *r) {
        if let Some(r) = rx_ready.recv_until_ns(monotonic_ns() + 20_000_000)? {
            if let Some(slot) = ready.get_mut(r.process as usize) {
                *slot = true;
            }
        }
        if let Some(f) = check_children(guard) {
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
    }
    Ok(())
}

/// A description of the first child that ended unexpectedly, if any.
fn check_children(guard: &mut RunGuard) -> Option<String> {
    for c in &mut guard.children {
        if let Some(exit) = c.poll() {
            if exit != children::Exit::Code(0) || c.role == Role::Plant {
                return Some(format!(
                    "{} (pid {}) ended with {exit}",
                    c.role.name(),
                    c.pid
                ));
            }
        }
    }
    let _ = guard.child(Role::Plant);
    None
}

/// Builds the records and the timing report from what was received.
fn assemble(
    opts: &RunOptions,
    prefix: &str,
    rec: &Recorder,
    t0: u64,
    t_end: u64,
    guard: &RunGuard,
    failure: Option<String>,
) -> RunReport {
    let s = &opts.scenario;
    let hist = || Histogram::<u64>::new(3).expect("3 significant digits is valid");
    let (mut wake, mut lat, mut s2c, mut comp, mut c2p) = (hist(), hist(), hist(), hist(), hist());
    let mut records = Vec::with_capacity(rec.states.len());
    let mut lost = 0u64;
    let (mut misses, mut rejected) = (0u64, 0u64);
    let mut last_label = ControllerLabel {
        kind: opts.controller,
        epoch: 1,
    };
    let mut last_gains = [0.0; 9];
    let period_ns = (s.dt * 1e9).round() as u64;
    let recorded = rec.applied_done.min(rec.ticks()) as usize;
    for k in 0..recorded {
        let (Some(st), Some(r), Some(a)) = (rec.states[k], rec.refs[k], rec.applied[k]) else {
            lost += [
                rec.states[k].is_none(),
                rec.refs[k].is_none(),
                rec.applied[k].is_none(),
            ]
            .iter()
            .filter(|m| **m)
            .count() as u64;
            continue;
        };
        match a.status {
            AppliedSample::STATUS_FAILSAFE_DEADLINE_MISS => misses += 1,
            AppliedSample::STATUS_FAILSAFE_REJECTED => rejected += 1,
            _ => {}
        }
        if a.status == AppliedSample::STATUS_APPLIED {
            match rec.commands[k]
                .iter()
                .flatten()
                .find(|c| c.epoch == a.epoch)
            {
                Some(c) => {
                    last_gains = c.gains;
                    last_label = ControllerLabel {
                        kind: kind_from_wire(c.kind).unwrap_or(last_label.kind),
                        epoch: c.epoch,
                    };
                    let _ = s2c.record(c.t_receive_ns.saturating_sub(a.t_state_publish_ns));
                    let _ = comp.record(c.t_publish_ns.saturating_sub(c.t_receive_ns));
                    let _ = c2p.record(a.t_command_ns.saturating_sub(c.t_publish_ns));
                }
                None => lost += 1,
            }
            let _ = lat.record(a.t_command_ns.saturating_sub(a.t_state_publish_ns));
        }
        if !opts.lockstep {
            let _ = wake.record(a.t_wake_ns.saturating_sub(t0 + a.k * period_ns));
        }
        records.push(TickRecord::new(
            k as u64,
            s.time_of(k as u64),
            st.eta,
            st.nu,
            r.eta_ref,
            a.tau,
            last_gains,
            last_label,
        ));
    }
    let mut memory = Memory {
        supervisor: children::peak_rss_kib(std::process::id() as i32).unwrap_or(0),
        ..Memory::default()
    };
    for c in &guard.children {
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
            "lockstep"
        } else {
            "realtime"
        },
        ticks: records.len() as u64,
        deadline_misses: misses,
        lost_samples: lost,
        rejected_commands: rejected,
        wake_lateness_us: LatencyStats::from_ns(&wake),
        loop_latency_us: LatencyStats::from_ns(&lat),
        swaps: Vec::new(),
        restarts: Vec::new(),
        breakdown_us: Breakdown {
            state_to_controller: LatencyStats::from_ns(&s2c),
            controller_compute: LatencyStats::from_ns(&comp),
            command_to_plant: LatencyStats::from_ns(&c2p),
        },
        memory_kib: memory,
        wall_time_s: wall,
        ticks_per_second: if wall > 0.0 {
            records.len() as f64 / wall
        } else {
            0.0
        },
        rt_priority: opts.rt_priority,
    };
    RunReport {
        prefix: prefix.to_string(),
        records,
        timing,
        failure,
    }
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
        "{} run: {} ticks in {:.2} s ({:.0} ticks/s), deadline misses {}, lost samples {}, rejected commands {}\n",
        t.mode, t.ticks, t.wall_time_s, t.ticks_per_second, t.deadline_misses, t.lost_samples, t.rejected_commands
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
