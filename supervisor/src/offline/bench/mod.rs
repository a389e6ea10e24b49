//! `asv bench`: the loop's latency and jitter against honest baselines, measured in one go on
//! the same machine: the real three-process loop (realtime and lockstep, with and without
//! spinning), bare two-process ping-pongs over iceoryx2 and a Unix socket (back to back, and
//! paced at the tick period like the loop), and `cyclictest` at the same period and policy.
//!
//! One file per stage: [`realtime`] (the loop against cyclictest), [`lockstep`] (lockstep,
//! the whole command and the back-to-back ping-pongs), [`baselines`] (the ping-pong and
//! cyclictest children), [`startup`], [`remote`] (`--remote`), and [`report`] (the report
//! and its table). [`bench`] runs them in order and judges the ratios.

use std::path::PathBuf;

use anyhow::{anyhow, Result};
use asv_controller::ControllerKind;

use crate::live::run::{self, RunOptions};
use asv_node::scenario::Scenario;
use asv_run_folder::timing_json::LatencyStats;

mod baselines;
mod lockstep;
mod realtime;
pub mod remote;
mod report;
mod startup;
#[cfg(test)]
mod tests;

pub(crate) use baselines::pingpong_row;
pub use report::{table, BenchRatio, BenchReport, BenchRow, ControllerRow};
pub use startup::startup_ratio;

/// Options of a bench run.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Scenario whose loop is measured.
    pub scenario: Scenario,
    /// Seconds of realtime loop (and of each paced baseline and of cyclictest).
    pub duration: f64,
    /// SCHED_FIFO priority for everything measured, where permitted.
    pub rt_priority: Option<i32>,
    /// Where the asv binaries are.
    pub bin_dir: PathBuf,
    /// Round trips of each back-to-back ping-pong.
    pub round_trips: u64,
    /// Repetitions of each lockstep run and back-to-back ping-pong (interleaved); the run
    /// with the median rate is reported, since a shared machine's noise moves single runs
    /// by 2× and more.
    pub repetitions: usize,
    /// CPU pins and the controller's wait for the loop runs (`--cpu`, `--controller-wait`).
    pub tuning: crate::live::run::Tuning,
    /// Ticks of each whole-command lockstep run ([`COMMAND_TICKS`] by default).
    pub command_ticks: u64,
    /// A controller binary to measure in the loop beside the built-in PID (e.g. the Python
    /// example): its realtime runs interleave with the built-in's under SCHED_OTHER.
    pub controller_bin: Option<PathBuf>,
    /// Also the loop with its controller ashore over Zenoh, beside Zenoh ping-pongs
    /// (`asv bench --remote`, [`remote`]).
    pub remote: bool,
}

/// SCHED_FIFO priority of the wake-up comparison's FIFO pass when `--rt-priority` is not
/// given (cyclictest's usual choice).
pub const WAKE_FIFO_PRIORITY: i32 = 80;
/// Ticks of the whole-command lockstep measurement (the goal is stated for these).
pub const COMMAND_TICKS: u64 = 100_000;
/// Goals of the issue, judged in the ratios.
pub const LOCKSTEP_TICKS_GOAL: f64 = 200_000.0;
/// Ticks per second of the whole `asv run --lockstep` command.
pub const COMMAND_TICKS_GOAL: f64 = 150_000.0;
/// Median time from `asv run` to tick 0, ms.
pub const STARTUP_GOAL_MS: f64 = 50.0;
/// The median of `values` (the mean of the middle two for an even count); NaN for none.
pub fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] + v[n / 2]) / 2.0,
    }
}

pub(crate) fn row(name: &str, mut r: BenchRow) -> BenchRow {
    r.name = name.to_string();
    r
}

pub(crate) fn ratio(
    name: &str,
    ours: f64,
    base: f64,
    goal: &str,
    met: impl Fn(f64) -> bool,
) -> BenchRatio {
    let r = if base > 0.0 { ours / base } else { f64::NAN };
    BenchRatio {
        name: name.to_string(),
        ratio: r,
        goal: goal.to_string(),
        met: met(r),
    }
}

/// What the stages add up to.
#[derive(Debug, Default)]
struct Findings {
    rows: Vec<BenchRow>,
    ratios: Vec<BenchRatio>,
    notes: Vec<String>,
}

/// What every stage runs under.
struct Ctx<'a> {
    opts: &'a BenchOptions,
    period_us: u64,
    /// Ticks of each paced measurement.
    paced_n: u64,
    /// Repetitions of each measurement.
    reps: usize,
}

impl<'a> Ctx<'a> {
    fn new(opts: &'a BenchOptions) -> Self {
        let period_us = (opts.scenario.dt * 1e6).round() as u64;
        Self {
            opts,
            period_us,
            paced_n: ((opts.duration * 1e6) / period_us as f64).round().max(10.0) as u64,
            reps: opts.repetitions.max(1),
        }
    }

    /// The scenario of the realtime loops: `--duration` long.
    fn realtime_scenario(&self) -> Result<Scenario> {
        self.opts
            .scenario
            .clone()
            .with_duration(self.opts.duration)
            .map_err(|e| anyhow!("{e}"))
    }

    /// A run of the built-in PID. SCHED_FIFO only where ticks are paced: spinning FIFO
    /// processes in lockstep would starve everyone else on a 2-core machine.
    fn run_options(
        &self,
        scenario: Scenario,
        lockstep: bool,
        no_spin: bool,
        rt: Option<i32>,
    ) -> RunOptions {
        RunOptions {
            scenario,
            controller: Some(ControllerKind::Pid),
            controller_bin: None,
            lockstep,
            rt_priority: if lockstep { None } else { rt },
            bin_dir: self.opts.bin_dir.clone(),
            progress: false,
            no_spin,
            tuning: self.opts.tuning.clone(),
            remote: None,
            out_dir: Default::default(),
        }
    }

    /// A run of the user's controller, as `asv run --controller-bin` takes it.
    fn external(&self, scenario: Scenario, lockstep: bool) -> Option<RunOptions> {
        self.opts.controller_bin.as_ref().map(|bin| RunOptions {
            controller: None,
            controller_bin: Some(bin.clone()),
            ..self.run_options(scenario, lockstep, false, None)
        })
    }

    /// Runs `o`; a failed run fails the bench, named `what`.
    fn run(&self, o: &RunOptions, what: &str) -> Result<asv_run_folder::timing_json::Timing> {
        let r = run::run(o)?;
        match &r.failure {
            Some(f) => Err(anyhow!("{what} failed: {f}")),
            None => Ok(r.timing),
        }
    }
}

/// Runs the whole suite.
pub fn bench(opts: &BenchOptions, mut progress: impl FnMut(&str)) -> Result<BenchReport> {
    let cpu_before = crate::host::CpuTimes::now();
    let ctx = Ctx::new(opts);
    let mut out = Findings::default();
    let rt = realtime::measure(&ctx, &mut progress, &mut out)?;
    progress("lockstep loops, whole lockstep commands and back-to-back ping-pongs");
    let b2b = lockstep::measure(&ctx)?;
    let controllers = controller_rows(&ctx, &rt, &b2b, &mut out.notes);
    out.rows.extend([
        row(
            "loop lockstep (spin-then-block): state→cmd",
            b2b.spin.clone(),
        ),
        row("loop lockstep (blocking): state→cmd", b2b.block.clone()),
        BenchRow {
            name: format!(
                "asv run --lockstep, whole command, {} ticks",
                opts.command_ticks
            ),
            latency: LatencyStats::default(),
            rate_per_s: Some(b2b.command_rate),
        },
    ]);
    progress("ping-pongs paced like the loop");
    let paced = baselines::paced(&ctx)?;
    let p = ctx.period_us;
    out.rows.extend([
        row("iceoryx2 ping-pong, blocking: RTT", b2b.iox_block.clone()),
        row("iceoryx2 ping-pong, 20 µs spin: RTT", b2b.iox_spin.clone()),
        row("unix-socket ping-pong: RTT", b2b.uds.clone()),
        row(
            &format!("iceoryx2 ping-pong, blocking, every {p} µs: RTT"),
            paced.iox.clone(),
        ),
        row(
            &format!("unix-socket ping-pong, every {p} µs: RTT"),
            paced.uds.clone(),
        ),
    ]);
    rt.cyclictest_rows(&ctx, &mut out);
    out.ratios.extend(rt.wake_ratios(&ctx));
    out.ratios.extend(goals(&ctx, &rt, &b2b, &paced));
    startup::measure(&ctx, &mut progress, &mut out)?;
    if opts.remote {
        progress("the loop with its controller ashore over Zenoh, and Zenoh ping-pongs");
        let r = remote::measure(opts, ctx.period_us, ctx.paced_n)?;
        out.rows.extend(r.rows);
        out.ratios.extend(r.ratios);
        out.notes.extend(r.notes);
    }
    let policy = match opts.rt_priority {
        Some(p) => format!(
            "SCHED_FIFO {p} (where permitted) for the paced measurements; lockstep and back-to-back runs use SCHED_OTHER"
        ),
        None => "SCHED_OTHER".into(),
    };
    out.notes.push(format!(
        "realtime loops: the median of {} pairs interleaved with cyclictest per policy (SCHED_FIFO at priority {}); lockstep loops, whole commands and back-to-back ping-pongs: the median of {} interleaved repetitions",
        ctx.reps, rt.fifo_priority, ctx.reps
    ));
    let steal_percent = match (cpu_before, crate::host::CpuTimes::now()) {
        (Some(a), Some(b)) => a.steal_percent_until(&b),
        _ => 0.0,
    };
    Ok(BenchReport {
        machine: machine(),
        policy,
        period_us: p as f64,
        rows: out.rows,
        ratios: out.ratios,
        notes: out.notes,
        controllers,
        host: asv_run_folder::timing_json::HostNoise {
            steal_percent,
            involuntary_context_switches: rt.switches(),
        },
    })
}

/// The goals of the loop against its baselines.
fn goals(
    ctx: &Ctx<'_>,
    rt: &realtime::Realtime,
    b2b: &lockstep::BackToBack,
    paced: &baselines::Paced,
) -> Vec<BenchRatio> {
    let rt_p99 = rt.loop_p99();
    vec![
        ratio(
            "loop realtime state→cmd p99 / iceoryx2 blocking ping-pong p99",
            rt_p99,
            b2b.iox_block.latency.p99,
            "≤ 2",
            |r| r <= 2.0,
        ),
        ratio(
            &format!(
                "loop realtime state→cmd p99 / unix-socket ping-pong every {} µs p99",
                ctx.period_us
            ),
            rt_p99,
            paced.uds.latency.p99,
            "< 1",
            |r| r < 1.0,
        ),
        ratio(
            "loop lockstep (spin-then-block) ticks/s / 200,000",
            b2b.spin.rate_per_s.unwrap_or(0.0),
            LOCKSTEP_TICKS_GOAL,
            "≥ 1",
            |r| r >= 1.0,
        ),
        ratio(
            "loop lockstep (blocking) ticks/s / iceoryx2 blocking ping-pong round trips/s",
            b2b.block.rate_per_s.unwrap_or(0.0),
            b2b.iox_block.rate_per_s.unwrap_or(0.0),
            "≥ 0.8",
            |r| r >= 0.8,
        ),
        ratio(
            &format!(
                "asv run --lockstep ({} ticks, spawn to exit) ticks/s / 150,000",
                ctx.opts.command_ticks
            ),
            b2b.command_rate,
            COMMAND_TICKS_GOAL,
            "≥ 1",
            |r| r >= 1.0,
        ),
    ]
}

/// With `--controller-bin`: the built-in PID and the user's controller side by side.
fn controller_rows(
    ctx: &Ctx<'_>,
    rt: &realtime::Realtime,
    b2b: &lockstep::BackToBack,
    notes: &mut Vec<String>,
) -> Vec<ControllerRow> {
    let Some(bin) = &ctx.opts.controller_bin else {
        return Vec::new();
    };
    let name = bin.file_name().map_or_else(
        || bin.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    notes.push(format!(
        "controllers: realtime under SCHED_OTHER, {} runs of each, interleaved with the built-in's; the state→cmd row is the run of median p99",
        ctx.reps
    ));
    vec![
        controller_row("pid (built in)", rt.builtin_runs(), &b2b.builtin_rates),
        controller_row(&name, &rt.external, &b2b.external_rates),
    ]
}

/// A controller's realtime runs and lockstep rates as one row of the comparison.
fn controller_row(
    name: &str,
    runs: &[asv_run_folder::timing_json::Timing],
    lockstep: &[f64],
) -> ControllerRow {
    let mut order: Vec<&asv_run_folder::timing_json::Timing> = runs.iter().collect();
    order.sort_by(|a, b| a.loop_latency_us.p99.total_cmp(&b.loop_latency_us.p99));
    let mid = order.get(order.len() / 2);
    ControllerRow {
        controller: name.to_string(),
        state_to_command: mid.map(|t| t.loop_latency_us).unwrap_or_default(),
        compute: mid
            .map(|t| t.breakdown_us.controller_compute)
            .unwrap_or_default(),
        deadline_misses: runs.iter().map(|t| t.deadline_misses).sum(),
        ticks: runs.iter().map(|t| t.ticks).sum(),
        controller_cpu_percent: median(
            &runs
                .iter()
                .map(|t| t.cpu_percent.controller)
                .collect::<Vec<_>>(),
        ),
        lockstep_ticks_per_s: median(lockstep),
    }
}

fn machine() -> String {
    let m = crate::host::this_machine();
    let cpu = match m.cpu_model.as_str() {
        "" => "unknown CPU",
        model => model,
    };
    format!("{cpu}, {} cores, Linux {}", m.cpus, m.kernel)
}
