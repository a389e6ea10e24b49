//! `timing.json`: the latency statistics and incident counts of a run (what the live loop's
//! recorder tallied, assembled by `run`), and the short human table `asv run` prints. The one
//! definition of the file: the live loop writes it, the report, compare and bench read it.

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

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
    /// The largest `max_i |τ_j − τ_{j−1}|` of the 100 ticks before it, to set the jump
    /// beside (absent from older files: 0).
    #[serde(default)]
    pub largest_change_before: f64,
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

/// A value per process of the run (`timing.json`'s `memory_kib`, `cpu_percent` and
/// `host.involuntary_context_switches`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct PerProcess<T = u64> {
    /// `asv-plant`.
    pub plant: T,
    /// `asv-controller`: the largest of its instances for a peak, their sum for a count.
    pub controller: T,
    /// `asv-reference`.
    pub reference: T,
    /// The supervisor itself.
    pub supervisor: T,
}

impl<T: Copy> PerProcess<T> {
    /// `f` of every process's value.
    pub fn map<U>(&self, f: impl Fn(T) -> U) -> PerProcess<U> {
        PerProcess {
            plant: f(self.plant),
            controller: f(self.controller),
            reference: f(self.reference),
            supervisor: f(self.supervisor),
        }
    }
}

/// CPU time (user + system) per process over the run, % of one core: what spinning costs
/// (controller instances together).
pub type CpuPercent = PerProcess<f64>;

/// Peak resident set size per process, KiB.
pub type Memory = PerProcess;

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

/// Involuntary context switches per process: how often the kernel took the CPU from a
/// process that could still run — a loop that misses its deadlines while these climb was
/// crowded out.
pub type ContextSwitches = PerProcess;

/// What the host did to the run (`timing.json`'s `host`), so that a bad tail can be told
/// apart from a bad loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct HostNoise {
    /// CPU time the hypervisor stole from the machine's virtual CPUs between tick 0 and the
    /// end of the run, % of all CPU time then (`/proc/stat`; 0 on bare metal).
    pub steal_percent: f64,
    /// Per process, from its start to its end.
    pub involuntary_context_switches: ContextSwitches,
}

/// Where the time from `asv run` to tick 0 went (`timing.json`'s `startup_ms`), ms. The
/// phases are consecutive stretches of the critical path, each ending when the *last* loop
/// process (plant, reference, controllers of the start) passed a milestone, from the
/// CLOCK_MONOTONIC times they report in their ready samples; a milestone some process passed
/// before the previous one ended adds nothing (phases are never negative), and the four add up
/// to `total`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct StartupMs {
    /// From the start of the run (before the supervisor joins it and spawns anything) until
    /// the last loop process began joining the run: the supervisor's own ports, fork and
    /// exec, and each process reading its arguments and scenario file.
    pub spawn: f64,
    /// Until the last one's iceoryx2 node existed.
    pub node_creation: f64,
    /// Until the last one had all its ports open (services opened or created, connected).
    pub connection: f64,
    /// Until tick 0: the supervisor seeing every ready sample, then the lead it gives START.
    pub handshake: f64,
    /// From the start of the run to tick 0's `t0`.
    pub total: f64,
}

impl StartupMs {
    /// The phases from the run's start `t_run`, the times each process began joining, had
    /// its node and had its ports (`(t_join, t_node, t_ports)`), and tick 0's `t0` (all
    /// CLOCK_MONOTONIC ns).
    pub fn from_milestones(t_run: u64, processes: &[(u64, u64, u64)], t0: u64) -> Self {
        let latest = |f: fn(&(u64, u64, u64)) -> u64| processes.iter().map(f).max().unwrap_or(0);
        let joined = t_run.max(latest(|p| p.0));
        let nodes = joined.max(latest(|p| p.1));
        let ports = nodes.max(latest(|p| p.2));
        let end = ports.max(t0);
        let ms = |a: u64, b: u64| (b - a) as f64 / 1e6;
        Self {
            spawn: ms(t_run, joined),
            node_creation: ms(joined, nodes),
            connection: ms(nodes, ports),
            handshake: ms(ports, end),
            total: ms(t_run, end),
        }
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
    /// Hand-overs from a remote controller that went quiet to the local fallback
    /// (`asv run --remote`; the fallback's first tick and jump are its `swaps` entry).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub failovers: Vec<FailoverRecord>,
    /// Where the loop latency goes.
    pub breakdown_us: Breakdown,
    /// Peak memory per process.
    pub memory_kib: Memory,
    /// CPU time per process over the run, % of one core (absent from older files: zeros).
    #[serde(default)]
    pub cpu_percent: CpuPercent,
    /// Wall-clock time from tick 0 to the last recorded tick, s.
    pub wall_time_s: f64,
    /// Ticks per second of wall-clock time.
    pub ticks_per_second: f64,
    /// SCHED_FIFO priority asked for.
    pub rt_priority: Option<i32>,
    /// How long after `t_k` the plant waits for `cmd_k` (`command_deadline · dt`), µs;
    /// absent from files written before it was recorded.
    #[serde(default)]
    pub command_deadline_us: Option<f64>,
    /// Steal time and involuntary context switches over the run (absent from files written
    /// before they were recorded: read as zeros).
    #[serde(default)]
    pub host: HostNoise,
    /// From `asv run` to tick 0, by phase (absent from older files: read as zeros).
    #[serde(default)]
    pub startup_ms: StartupMs,
    /// `asv run --remote`: the Zenoh bridge's counters — samples forwarded each way and
    /// network messages refused, by kind (docs/remote.md); absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub remote: Option<serde_json::Value>,
}

/// A failover to the local fallback (`timing.json` `failovers`, run.json's timeline).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FailoverRecord {
    /// The tick the loop had reached when the silence was noticed.
    pub detected_at_tick: u64,
    /// The remote controller that went quiet, e.g. `pid#2`.
    pub from: String,
    /// The fallback epoch it was handed to, e.g. `pid#3`.
    pub to: String,
    /// Why: how long it was silent, or its rejected commands.
    pub cause: String,
}
