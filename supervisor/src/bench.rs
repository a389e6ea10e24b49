//! `asv bench`: the loop's latency and jitter against honest baselines, measured in one go on
//! the same machine: the real three-process loop (realtime and lockstep, with and without
//! spinning), bare two-process ping-pongs over iceoryx2 and a Unix socket (back to back, and
//! paced at the tick period like the loop), and `cyclictest` at the same period and policy.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{anyhow, Context, Result};
use asv_controller::ControllerKind;
use serde::{Deserialize, Serialize};

use crate::run::{self, LatencyStats, RunOptions};
use crate::scenario::Scenario;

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
    pub tuning: crate::run::Tuning,
    /// Ticks of each whole-command lockstep run ([`COMMAND_TICKS`] by default).
    pub command_ticks: u64,
    /// A controller binary to measure in the loop beside the built-in PID (e.g. the Python
    /// example): its realtime runs interleave with the built-in's under SCHED_OTHER.
    pub controller_bin: Option<PathBuf>,
    /// Also the loop with its controller ashore over Zenoh, beside Zenoh ping-pongs
    /// (`asv bench --remote`, [`crate::bench_remote`]).
    pub remote: bool,
}

/// One controller in the loop, realtime under SCHED_OTHER (median of the runs) and lockstep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerRow {
    /// The controller: `pid (built in)` or the binary's file name.
    pub controller: String,
    /// Realtime state→cmd of the run with the median p99, µs.
    pub state_to_command: LatencyStats,
    /// Its share of that: the controller's compute, µs.
    pub compute: LatencyStats,
    /// Deadline misses over all its realtime runs.
    pub deadline_misses: u64,
    /// Realtime ticks over all its runs.
    pub ticks: u64,
    /// The controller process's CPU use in the realtime runs, % of a core (median).
    pub controller_cpu_percent: f64,
    /// Lockstep ticks per second (median run).
    pub lockstep_ticks_per_s: f64,
}

/// One measured row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchRow {
    /// What was measured.
    pub name: String,
    /// Latency percentiles in µs.
    #[serde(flatten)]
    pub latency: LatencyStats,
    /// Operations per second (ticks or round trips), where meaningful.
    pub rate_per_s: Option<f64>,
}

/// A ratio of ours to a baseline, with the goal it is judged against.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchRatio {
    /// What is compared.
    pub name: String,
    /// Ours divided by the baseline; NaN (JSON `null`) when the baseline measured zero.
    #[serde(deserialize_with = "nan_from_null")]
    pub ratio: f64,
    /// The goal, in words.
    pub goal: String,
    /// Whether the goal was met.
    pub met: bool,
}

/// The whole report (`--json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    /// CPU model, cores and kernel.
    pub machine: String,
    /// Scheduling policy of everything measured.
    pub policy: String,
    /// Tick period, µs.
    pub period_us: f64,
    /// Rows.
    pub rows: Vec<BenchRow>,
    /// Ratios against the baselines.
    pub ratios: Vec<BenchRatio>,
    /// Things the user should know (cyclictest missing, RT not permitted, …).
    pub notes: Vec<String>,
    /// The built-in PID and `--controller-bin` side by side (empty without it).
    #[serde(default)]
    pub controllers: Vec<ControllerRow>,
    /// CPU time the hypervisor stole over the whole bench, % (`/proc/stat`), and the
    /// realtime loop's involuntary context switches per process: a bad tail with these high
    /// was the host's, not the loop's (absent from older reports: zeros).
    #[serde(default)]
    pub host: crate::run::HostNoise,
}

/// serde_json writes a NaN as `null`; this reads it back as NaN, so a report round-trips.
fn nan_from_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Option::<f64>::deserialize(d).map(|v| v.unwrap_or(f64::NAN))
}

/// The parts of `asv-pingpong --json`'s line the bench uses (other keys are ignored).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct PingPongJson {
    round_trips_per_s: f64,
    rtt_us: PingPongRtt,
    round_trips: u64,
}

/// Round-trip time percentiles of a ping-pong, µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct PingPongRtt {
    p50: f64,
    p90: f64,
    p99: f64,
    p999: f64,
    max: f64,
}

fn pingpong(
    bin_dir: &Path,
    transport: &str,
    extra: &[String],
    rt: Option<i32>,
) -> Result<BenchRow> {
    let program = crate::children::Program::find(bin_dir, "asv-pingpong")?;
    let bin = program.path.clone();
    let mut cmd = program.command();
    if let Some(p) = rt {
        fifo_before_exec(&mut cmd, p);
    }
    cmd.args(["--transport", transport, "--json"]).args(extra);
    let out = cmd
        .output()
        .with_context(|| format!("running {}", bin.display()))?;
    if !out.status.success() {
        return Err(anyhow!(
            "asv-pingpong --transport {transport} failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    pingpong_row(&out.stdout, "asv-pingpong")
}

/// The row of a ping-pong's `--json` line (`asv-pingpong`, `asv-bridge pingpong`: the last
/// line of `stdout` that is JSON).
pub(crate) fn pingpong_row(stdout: &[u8], program: &str) -> Result<BenchRow> {
    let text = String::from_utf8_lossy(stdout);
    let line = text
        .lines()
        .rev()
        .find(|l| l.trim_start().starts_with('{'))
        .ok_or_else(|| anyhow!("{program} printed no JSON"))?;
    let j: PingPongJson =
        serde_json::from_str(line).with_context(|| format!("parsing {program} --json"))?;
    Ok(BenchRow {
        name: String::new(),
        latency: LatencyStats {
            samples: j.round_trips,
            p50: j.rtt_us.p50,
            p90: j.rtt_us.p90,
            p99: j.rtt_us.p99,
            p999: j.rtt_us.p999,
            max: j.rtt_us.max,
        },
        rate_per_s: Some(j.round_trips_per_s),
    })
}

/// Runs `cyclictest` for `loops` cycles at `interval_us`; `None` if it is not installed.
fn cyclictest(interval_us: u64, loops: u64, rt: Option<i32>) -> Result<Option<BenchRow>> {
    let mut cmd = Command::new("cyclictest");
    cmd.args([
        "-q",
        "-m",
        "-i",
        &interval_us.to_string(),
        "-l",
        &loops.to_string(),
        "-h",
        "20000",
    ]);
    if let Some(p) = rt {
        cmd.args(["-p", &p.to_string()]);
    }
    let out = match cmd.output() {
        Ok(o) => o,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).context("running cyclictest"),
    };
    if !out.status.success() {
        return Err(anyhow!(
            "cyclictest failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let mut hist: Vec<(u64, u64)> = Vec::new();
    let mut max = 0u64;
    for l in text.lines() {
        if let Some(m) = l.strip_prefix("# Max Latencies:") {
            max = m.trim().parse().unwrap_or(0);
            continue;
        }
        if l.starts_with('#') {
            continue;
        }
        let mut f = l.split_whitespace();
        if let (Some(v), Some(c)) = (f.next(), f.next()) {
            if let (Ok(v), Ok(c)) = (v.parse::<u64>(), c.parse::<u64>()) {
                if c > 0 {
                    hist.push((v, c));
                }
            }
        }
    }
    let n: u64 = hist.iter().map(|(_, c)| c).sum();
    let q = |p: f64| {
        let mut acc = 0;
        for (v, c) in &hist {
            acc += c;
            if acc as f64 >= p * n as f64 {
                return *v as f64;
            }
        }
        max as f64
    };
    Ok(Some(BenchRow {
        name: String::new(),
        latency: LatencyStats {
            samples: n,
            p50: q(0.5),
            p90: q(0.9),
            p99: q(0.99),
            p999: q(0.999),
            max: max as f64,
        },
        rate_per_s: None,
    }))
}

fn machine() -> String {
    let m = crate::host::Machine::this();
    let cpu = match m.cpu_model.as_str() {
        "" => "unknown CPU",
        model => model,
    };
    format!("{cpu}, {} cores, Linux {}", m.cpus, m.kernel)
}

/// The run with the median rate.
fn median_by_rate(mut runs: Vec<BenchRow>) -> BenchRow {
    runs.sort_by(|a, b| {
        a.rate_per_s
            .unwrap_or(0.0)
            .total_cmp(&b.rate_per_s.unwrap_or(0.0))
    });
    let mid = runs.len() / 2;
    runs.swap_remove(mid)
}

/// A controller's realtime runs and lockstep rates as one row of the comparison.
fn controller_row(name: &str, runs: &[run::Timing], lockstep: &[f64]) -> ControllerRow {
    let mut order: Vec<&run::Timing> = runs.iter().collect();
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
/// Runs whose start-up is measured (the goal is a median of 20).
const STARTUP_RUNS: usize = 20;
/// Each of them is this long (10 ticks at 10 ms): start-up, not the loop, is measured.
const STARTUP_RUN_S: f64 = 0.1;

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

/// The start-up goal from the time to tick 0 of repeated runs (`timing.json`
/// `startup_ms.total`, ms): their median against [`STARTUP_GOAL_MS`]; `None` without runs.
pub fn startup_ratio(totals_ms: &[f64]) -> Option<BenchRatio> {
    if totals_ms.is_empty() {
        return None;
    }
    let m = median(totals_ms);
    Some(BenchRatio {
        name: format!(
            "start-up to tick 0, median of {} runs, ms / {STARTUP_GOAL_MS}",
            totals_ms.len()
        ),
        ratio: m / STARTUP_GOAL_MS,
        goal: "≤ 1".into(),
        met: m <= STARTUP_GOAL_MS,
    })
}

/// Makes `cmd`'s process SCHED_FIFO at `priority` before it executes (as `chrt -f` does; a
/// refusal fails the spawn, which names the error).
fn fifo_before_exec(cmd: &mut Command, priority: i32) {
    use std::os::unix::process::CommandExt;
    // SAFETY: the closure runs in the forked child before exec and calls only
    // sched_setscheduler, an async-signal-safe system call, on plain stack data.
    unsafe {
        cmd.pre_exec(move || {
            let param = libc::sched_param {
                sched_priority: priority,
            };
            match libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) {
                0 => Ok(()),
                _ => Err(std::io::Error::last_os_error()),
            }
        });
    }
}

/// Whether this process may use SCHED_FIFO (root or CAP_SYS_NICE): `chrt` says.
fn fifo_permitted() -> bool {
    Command::new("chrt")
        .args(["-f", "1", "true"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// One policy's interleaved pairs of (realtime loop, cyclictest).
struct WakePass {
    /// The realtime runs' timing, in order.
    runs: Vec<run::Timing>,
    /// cyclictest of each pair (`None`: not installed).
    cyclictest: Vec<BenchRow>,
}

impl WakePass {
    /// Median over the pairs of ours / cyclictest's p99.9 (NaN without cyclictest).
    fn ratio(&self) -> f64 {
        let r: Vec<f64> = self
            .runs
            .iter()
            .zip(&self.cyclictest)
            .map(|(t, c)| t.wake_lateness_us.p999 / c.latency.p999)
            .collect();
        median(&r)
    }

    /// The run of median wake-up p99.9, for the rows.
    fn median_run(&self) -> &run::Timing {
        let mut i: Vec<usize> = (0..self.runs.len()).collect();
        i.sort_by(|a, b| {
            self.runs[*a]
                .wake_lateness_us
                .p999
                .total_cmp(&self.runs[*b].wake_lateness_us.p999)
        });
        &self.runs[i[i.len() / 2]]
    }

    /// The median of the realtime runs' state→cmd p99.
    fn loop_p99(&self) -> f64 {
        median(
            &self
                .runs
                .iter()
                .map(|t| t.loop_latency_us.p99)
                .collect::<Vec<_>>(),
        )
    }
}

/// Times the whole `asv run --lockstep` command for `ticks` ticks, from spawn to exit, as a
/// child process; ticks per second.
fn whole_command(opts: &BenchOptions, ticks: u64, scratch: &Path, i: usize) -> Result<f64> {
    let exe = std::env::current_exe().context("locating the asv binary")?;
    let out = scratch.join(format!("run-{i}"));
    let duration = ticks as f64 * opts.scenario.dt;
    let started = std::time::Instant::now();
    let o = Command::new(exe)
        .arg("run")
        .arg(&opts.scenario.source)
        .args(["--lockstep", "-q", "--duration", &format!("{duration}")])
        .arg("--bin-dir")
        .arg(&opts.bin_dir)
        .arg("--out")
        .arg(&out)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .output()
        .context("running asv run --lockstep")?;
    let elapsed = started.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&out);
    if !o.status.success() {
        return Err(anyhow!(
            "asv run --lockstep failed: {}",
            String::from_utf8_lossy(&o.stderr)
        ));
    }
    Ok(ticks as f64 / elapsed)
}

/// A fresh folder only this process uses, for the whole-command runs' output.
fn scratch_dir() -> Result<PathBuf> {
    use std::os::unix::fs::DirBuilderExt;
    let dir = std::env::temp_dir().join(format!(
        "asv-bench-{}-{}",
        std::process::id(),
        asv_ipc::monotonic_ns()
    ));
    // Not there before (create, not open): nobody else's folder or link is written into.
    std::fs::DirBuilder::new()
        .mode(0o700)
        .create(&dir)
        .with_context(|| format!("creating {}", dir.display()))?;
    Ok(dir)
}

/// Runs the whole suite.
pub fn bench(opts: &BenchOptions, mut progress: impl FnMut(&str)) -> Result<BenchReport> {
    let s = &opts.scenario;
    let period_us = (s.dt * 1e6).round() as u64;
    let cpu_before = crate::host::CpuTimes::now();
    let mut notes = Vec::new();
    let mut rows = Vec::new();
    let reps = opts.repetitions.max(1);
    // SCHED_FIFO only where ticks are paced: spinning FIFO processes in lockstep would
    // starve everyone else on a 2-core machine.
    let run_opts =
        |scenario: Scenario, lockstep: bool, no_spin: bool, rt: Option<i32>| RunOptions {
            scenario,
            controller: Some(ControllerKind::Pid),
            controller_bin: None,
            lockstep,
            rt_priority: if lockstep { None } else { rt },
            bin_dir: opts.bin_dir.clone(),
            progress: false,
            no_spin,
            tuning: opts.tuning.clone(),
            remote: None,
            out_dir: Default::default(),
        };
    let paced_n = ((opts.duration * 1e6) / period_us as f64).round().max(10.0) as u64;

    // (a) The wake-up against cyclictest, per policy: interleaved pairs, so that both see
    // the same host.
    let rt_scenario = s
        .clone()
        .with_duration(opts.duration)
        .map_err(|e| anyhow!("{e}"))?;
    let fifo = fifo_permitted();
    let fifo_priority = opts.rt_priority.unwrap_or(WAKE_FIFO_PRIORITY);
    let mut policies = vec![("SCHED_OTHER", None)];
    if fifo {
        policies.push(("SCHED_FIFO", Some(fifo_priority)));
    } else {
        notes.push(
            "SCHED_FIFO is not permitted (needs root or CAP_SYS_NICE): no SCHED_FIFO wake-up comparison"
                .into(),
        );
    }
    let mut passes = Vec::new();
    let mut misses = 0;
    let mut cyclictest_missing = false;
    // A user's controller, as `asv run --controller-bin` takes it.
    let external = |scenario: Scenario, lockstep: bool| -> Option<RunOptions> {
        opts.controller_bin.as_ref().map(|bin| RunOptions {
            controller: None,
            controller_bin: Some(bin.clone()),
            ..run_opts(scenario, lockstep, false, None)
        })
    };
    let mut external_rt: Vec<run::Timing> = Vec::new();
    let mut external_lockstep: Vec<f64> = Vec::new();
    for (policy, rt) in &policies {
        progress(&format!(
            "realtime loop and cyclictest under {policy}, {reps} interleaved pairs"
        ));
        let mut pass = WakePass {
            runs: Vec::new(),
            cyclictest: Vec::new(),
        };
        for _ in 0..reps {
            let r = run::run(&run_opts(rt_scenario.clone(), false, false, *rt))?;
            if let Some(f) = &r.failure {
                return Err(anyhow!("realtime loop failed: {f}"));
            }
            misses += r.timing.deadline_misses;
            pass.runs.push(r.timing);
            match cyclictest(period_us, paced_n, *rt)? {
                Some(c) => pass.cyclictest.push(c),
                None => cyclictest_missing = true,
            }
            if let (None, Some(ext)) = (rt, external(rt_scenario.clone(), false)) {
                let r = run::run(&ext)?;
                if let Some(f) = &r.failure {
                    return Err(anyhow!(
                        "realtime loop with the controller binary failed: {f}"
                    ));
                }
                external_rt.push(r.timing);
            }
        }
        passes.push((*policy, pass));
    }
    if misses > 0 {
        notes.push(format!(
            "realtime loops: {misses} deadline misses in {} runs",
            reps * passes.len()
        ));
    }
    // The rows and the latency ratios come from the pass of the paced measurements' policy.
    let main = if opts.rt_priority.is_some() && fifo {
        1
    } else {
        0
    };
    for (policy, pass) in &passes {
        let t = pass.median_run();
        let tag = if *policy == "SCHED_OTHER" {
            String::new()
        } else {
            format!(" ({policy})")
        };
        rows.push(BenchRow {
            name: format!("loop realtime{tag}: wake-up lateness"),
            latency: t.wake_lateness_us,
            rate_per_s: None,
        });
        rows.push(BenchRow {
            name: format!("loop realtime{tag}: state→cmd"),
            latency: t.loop_latency_us,
            rate_per_s: Some(t.ticks_per_second),
        });
    }
    let rt_loop_p99 = passes[main].1.loop_p99();
    let rt_switches = passes[main]
        .1
        .median_run()
        .host
        .involuntary_context_switches;

    progress("lockstep loops, whole lockstep commands and back-to-back ping-pongs");
    let n = opts.round_trips.to_string();
    let back_to_back = [
        "--round-trips".to_string(),
        n,
        "--warmup".into(),
        "1000".into(),
    ];
    let scratch = scratch_dir()?;
    let mut reps_rows: [Vec<BenchRow>; 5] = Default::default();
    let mut command_rates = Vec::new();
    let measured = (|| -> Result<()> {
        for i in 0..reps {
            for (j, no_spin) in [(0, false), (1, true)] {
                let r = run::run(&run_opts(s.clone(), true, no_spin, None))?;
                if let Some(f) = &r.failure {
                    return Err(anyhow!("lockstep loop failed: {f}"));
                }
                reps_rows[j].push(BenchRow {
                    name: String::new(),
                    latency: r.timing.loop_latency_us,
                    rate_per_s: Some(r.timing.ticks_per_second),
                });
            }
            command_rates.push(whole_command(opts, opts.command_ticks, &scratch, i)?);
            if let Some(ext) = external(s.clone(), true) {
                let r = run::run(&ext)?;
                if let Some(f) = &r.failure {
                    return Err(anyhow!(
                        "lockstep loop with the controller binary failed: {f}"
                    ));
                }
                external_lockstep.push(r.timing.ticks_per_second);
            }
            for (j, t) in [(2, "iox-block"), (3, "iox-spin"), (4, "uds")] {
                reps_rows[j].push(pingpong(&opts.bin_dir, t, &back_to_back, None)?);
            }
        }
        Ok(())
    })();
    let _ = std::fs::remove_dir_all(&scratch);
    measured?;
    let builtin_lockstep: Vec<f64> = reps_rows[0].iter().filter_map(|r| r.rate_per_s).collect();
    let mut controllers = Vec::new();
    if let Some(bin) = &opts.controller_bin {
        let name = bin.file_name().map_or_else(
            || bin.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        controllers.push(controller_row(
            "pid (built in)",
            &passes[0].1.runs,
            &builtin_lockstep,
        ));
        controllers.push(controller_row(&name, &external_rt, &external_lockstep));
        notes.push(format!(
            "controllers: realtime under SCHED_OTHER, {reps} runs of each, interleaved with the built-in's; the state→cmd row is the run of median p99"
        ));
    }
    let [ls_spin, ls_block, iox_block, iox_spin, uds] = reps_rows.map(median_by_rate);
    let lockstep_rates = [
        ls_spin.rate_per_s.unwrap_or(0.0),
        ls_block.rate_per_s.unwrap_or(0.0),
    ];
    let command_rate = median(&command_rates);
    rows.push(row("loop lockstep (spin-then-block): state→cmd", ls_spin));
    rows.push(row("loop lockstep (blocking): state→cmd", ls_block));
    rows.push(BenchRow {
        name: format!(
            "asv run --lockstep, whole command, {} ticks",
            opts.command_ticks
        ),
        latency: LatencyStats::default(),
        rate_per_s: Some(command_rate),
    });
    let paced = [
        "--round-trips".to_string(),
        paced_n.to_string(),
        "--warmup".into(),
        "10".into(),
        "--interval-us".into(),
        period_us.to_string(),
    ];
    progress("ping-pongs paced like the loop");
    let uds_paced = pingpong(&opts.bin_dir, "uds", &paced, opts.rt_priority)?;
    let iox_paced = pingpong(&opts.bin_dir, "iox-block", &paced, opts.rt_priority)?;
    rows.push(row("iceoryx2 ping-pong, blocking: RTT", iox_block.clone()));
    rows.push(row("iceoryx2 ping-pong, 20 µs spin: RTT", iox_spin.clone()));
    rows.push(row("unix-socket ping-pong: RTT", uds.clone()));
    rows.push(row(
        &format!("iceoryx2 ping-pong, blocking, every {period_us} µs: RTT"),
        iox_paced.clone(),
    ));
    rows.push(row(
        &format!("unix-socket ping-pong, every {period_us} µs: RTT"),
        uds_paced.clone(),
    ));
    if cyclictest_missing {
        notes.push(
            "cyclictest is not installed (Debian package rt-tests): no timer baseline".into(),
        );
    }
    for (policy, pass) in &passes {
        if let Some(c) = pass.cyclictest.get(pass.cyclictest.len() / 2) {
            let tag = if *policy == "SCHED_OTHER" {
                String::new()
            } else {
                format!(" ({policy})")
            };
            rows.push(row(
                &format!("cyclictest -i {period_us}{tag}: wake-up latency"),
                c.clone(),
            ));
        }
    }

    let mut ratios = Vec::new();
    for (policy, pass) in &passes {
        if !pass.cyclictest.is_empty() {
            ratios.push(BenchRatio {
                name: format!(
                    "loop wake-up lateness p99.9 / cyclictest p99.9, {policy}, median of {reps} pairs"
                ),
                ratio: pass.ratio(),
                goal: "≤ 1.25".into(),
                met: pass.ratio() <= 1.25,
            });
        }
    }
    ratios.extend([
        ratio(
            "loop realtime state→cmd p99 / iceoryx2 blocking ping-pong p99",
            rt_loop_p99,
            iox_block.latency.p99,
            "≤ 2",
            |r| r <= 2.0,
        ),
        ratio(
            &format!(
                "loop realtime state→cmd p99 / unix-socket ping-pong every {period_us} µs p99"
            ),
            rt_loop_p99,
            uds_paced.latency.p99,
            "< 1",
            |r| r < 1.0,
        ),
        ratio(
            "loop lockstep (spin-then-block) ticks/s / 200,000",
            lockstep_rates[0],
            LOCKSTEP_TICKS_GOAL,
            "≥ 1",
            |r| r >= 1.0,
        ),
        ratio(
            "loop lockstep (blocking) ticks/s / iceoryx2 blocking ping-pong round trips/s",
            lockstep_rates[1],
            iox_block.rate_per_s.unwrap_or(0.0),
            "≥ 0.8",
            |r| r >= 0.8,
        ),
        ratio(
            &format!(
                "asv run --lockstep ({} ticks, spawn to exit) ticks/s / 150,000",
                opts.command_ticks
            ),
            command_rate,
            COMMAND_TICKS_GOAL,
            "≥ 1",
            |r| r >= 1.0,
        ),
    ]);
    progress(&format!(
        "start-up to tick 0, {STARTUP_RUNS} short lockstep runs"
    ));
    let short = s
        .clone()
        .with_duration(STARTUP_RUN_S)
        .map_err(|e| anyhow!("{e}"))?;
    let mut startups = Vec::with_capacity(STARTUP_RUNS);
    for _ in 0..STARTUP_RUNS {
        let r = run::run(&run_opts(short.clone(), true, false, None))?;
        if let Some(f) = &r.failure {
            return Err(anyhow!("start-up run failed: {f}"));
        }
        startups.push(r.timing.startup_ms);
    }
    let phase =
        |f: fn(&crate::run::StartupMs) -> f64| median(&startups.iter().map(f).collect::<Vec<_>>());
    notes.push(format!(
        "start-up to tick 0, medians of {STARTUP_RUNS} runs [ms]: spawn {:.1}, node creation {:.1}, connection {:.1}, handshake {:.1}, total {:.1} (timed inside the supervisor, from the start of the run)",
        phase(|p| p.spawn),
        phase(|p| p.node_creation),
        phase(|p| p.connection),
        phase(|p| p.handshake),
        phase(|p| p.total),
    ));
    ratios.extend(startup_ratio(
        &startups.iter().map(|p| p.total).collect::<Vec<_>>(),
    ));
    if opts.remote {
        progress("the loop with its controller ashore over Zenoh, and Zenoh ping-pongs");
        let r = crate::bench_remote::measure(opts, period_us, paced_n)?;
        rows.extend(r.rows);
        ratios.extend(r.ratios);
        notes.extend(r.notes);
    }
    let policy = match opts.rt_priority {
        Some(p) => format!(
            "SCHED_FIFO {p} (where permitted) for the paced measurements; lockstep and back-to-back runs use SCHED_OTHER"
        ),
        None => "SCHED_OTHER".into(),
    };
    notes.push(format!(
        "realtime loops: the median of {reps} pairs interleaved with cyclictest per policy (SCHED_FIFO at priority {fifo_priority}); lockstep loops, whole commands and back-to-back ping-pongs: the median of {reps} interleaved repetitions"
    ));
    let steal_percent = match (cpu_before, crate::host::CpuTimes::now()) {
        (Some(a), Some(b)) => a.steal_percent_until(&b),
        _ => 0.0,
    };
    Ok(BenchReport {
        machine: machine(),
        policy,
        period_us: period_us as f64,
        rows,
        ratios,
        notes,
        controllers,
        host: crate::run::HostNoise {
            steal_percent,
            involuntary_context_switches: rt_switches,
        },
    })
}

/// The report as a table.
pub fn table(r: &BenchReport) -> String {
    let c = &r.host.involuntary_context_switches;
    let mut s = format!(
        "{}\npolicy: {}, period {} µs\nhost: steal {:.1} % of CPU time over the bench; realtime loop involuntary context switches: plant {}, controller {}, reference {}, supervisor {}\n\n",
        r.machine, r.policy, r.period_us, r.host.steal_percent, c.plant, c.controller, c.reference, c.supervisor
    );
    s.push_str(&format!(
        "{:<58}{:>8}{:>9}{:>9}{:>9}{:>9}{:>9}{:>11}\n",
        "[µs]", "samples", "p50", "p90", "p99", "p99.9", "max", "rate/s"
    ));
    for row in &r.rows {
        let l = &row.latency;
        let rate = row.rate_per_s.map_or(String::new(), |v| format!("{v:.0}"));
        s.push_str(&format!(
            "{:<58}{:>8}{:>9.1}{:>9.1}{:>9.1}{:>9.1}{:>9.1}{:>11}\n",
            row.name, l.samples, l.p50, l.p90, l.p99, l.p999, l.max, rate
        ));
    }
    s.push('\n');
    for x in &r.ratios {
        s.push_str(&format!(
            "{:<84}{:>8.3}  goal {} {}\n",
            x.name,
            x.ratio,
            x.goal,
            if x.met { "(met)" } else { "(NOT met)" }
        ));
    }
    if !r.controllers.is_empty() {
        s.push_str(&format!(
            "\n{:<30}{:>9}{:>9}{:>9}{:>12}{:>9}{:>14}{:>12}{:>12}\n",
            "controller [µs]",
            "p50",
            "p99",
            "p99.9",
            "compute p50",
            "misses",
            "ticks",
            "CPU %",
            "lockstep/s"
        ));
        for c in &r.controllers {
            let l = &c.state_to_command;
            s.push_str(&format!(
                "{:<30}{:>9.1}{:>9.1}{:>9.1}{:>12.1}{:>9}{:>14}{:>12.1}{:>12.0}\n",
                c.controller,
                l.p50,
                l.p99,
                l.p999,
                c.compute.p50,
                c.deadline_misses,
                c.ticks,
                c.controller_cpu_percent,
                c.lockstep_ticks_per_s
            ));
        }
    }
    for n in &r.notes {
        s.push_str(&format!("note: {n}\n"));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(p50: f64) -> LatencyStats {
        LatencyStats {
            samples: 1000,
            p50,
            p90: p50 * 1.5,
            p99: p50 * 4.0,
            p999: p50 * 9.0,
            max: p50 * 30.1,
        }
    }

    fn report() -> BenchReport {
        BenchReport {
            machine: "Test CPU, 2 cores, Linux 6.1".into(),
            policy: "SCHED_OTHER".into(),
            period_us: 10_000.0,
            rows: vec![
                BenchRow {
                    name: "loop realtime: state→cmd".into(),
                    latency: stats(0.1 + 0.2),
                    rate_per_s: Some(99.97),
                },
                BenchRow {
                    name: "cyclictest -i 10000: wake-up latency".into(),
                    latency: LatencyStats::default(),
                    rate_per_s: None,
                },
            ],
            ratios: vec![BenchRatio {
                name: "loop / ping-pong".into(),
                ratio: 1.0 / 3.0,
                goal: "≤ 2".into(),
                met: true,
            }],
            notes: vec!["cyclictest is not installed".into()],
            controllers: vec![ControllerRow {
                controller: "pid_controller.py".into(),
                state_to_command: stats(400.0),
                compute: stats(25.0),
                deadline_misses: 2,
                ticks: 3000,
                controller_cpu_percent: 4.5,
                lockstep_ticks_per_s: 21_000.0,
            }],
            host: crate::run::HostNoise {
                steal_percent: 3.25,
                involuntary_context_switches: crate::run::ContextSwitches {
                    plant: 1,
                    controller: 2,
                    reference: 3,
                    supervisor: 4,
                },
            },
        }
    }

    #[test]
    fn the_table_header_says_the_machine_the_policy_and_the_host_noise() {
        let t = table(&report());
        let head: Vec<&str> = t.lines().take(3).collect();
        assert_eq!(
            head,
            [
                "Test CPU, 2 cores, Linux 6.1",
                "policy: SCHED_OTHER, period 10000 µs",
                "host: steal 3.2 % of CPU time over the bench; realtime loop involuntary context switches: plant 1, controller 2, reference 3, supervisor 4",
            ]
        );
    }

    #[test]
    fn the_controller_comparison_is_a_section_of_the_table() {
        let t = table(&report());
        let line = t
            .lines()
            .find(|l| l.starts_with("pid_controller.py"))
            .expect("the controller's row");
        let cells: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(
            cells,
            [
                "pid_controller.py",
                "400.0",
                "1600.0",
                "3600.0",
                "25.0",
                "2",
                "3000",
                "4.5",
                "21000"
            ]
        );
        let mut r = report();
        r.controllers.clear();
        assert!(!table(&r).contains("controller [µs]"));
    }

    #[test]
    fn the_bench_report_reads_back_as_written() {
        let r = report();
        let text = serde_json::to_string_pretty(&r).expect("serialising");
        let back: BenchReport = serde_json::from_str(&text).expect("reading back");
        assert_eq!(back, r);
        assert!(text.contains("\"p50\": 0.30000000000000004"), "{text}");
    }

    #[test]
    fn a_ratio_against_a_zero_baseline_reads_back_as_nan() {
        let mut r = report();
        r.ratios[0] = ratio("x / zero", 1.0, 0.0, "< 1", |v| v < 1.0);
        let text = serde_json::to_string(&r).expect("serialising");
        assert!(text.contains("\"ratio\":null"), "{text}");
        let back: BenchReport = serde_json::from_str(&text).expect("reading back");
        assert!(back.ratios[0].ratio.is_nan());
        assert_eq!(serde_json::to_string(&back).expect("serialising"), text);
    }

    #[test]
    fn medians_and_the_start_up_goal() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&[]).is_nan());
        assert_eq!(startup_ratio(&[]), None);
        let mut runs: Vec<f64> = (1..=20).map(|i| 30.0 + i as f64).collect();
        runs.reverse();
        // The middle two of 31..=50 ms are 40 and 41.
        let r = startup_ratio(&runs).expect("20 runs");
        assert_eq!(
            r,
            BenchRatio {
                name: "start-up to tick 0, median of 20 runs, ms / 50".into(),
                ratio: 40.5 / 50.0,
                goal: "≤ 1".into(),
                met: true,
            }
        );
        runs.push(400.0);
        runs.push(400.0);
        runs.push(400.0);
        assert_eq!(startup_ratio(&runs).map(|r| r.ratio), Some(42.0 / 50.0));
        let slow = startup_ratio(&[60.0, 70.0, 55.0]).expect("3 runs");
        assert_eq!((slow.ratio, slow.met), (60.0 / 50.0, false));
    }

    #[test]
    fn the_ping_pong_line_reads_back_as_written() {
        let j = PingPongJson {
            round_trips_per_s: 81234.5,
            rtt_us: PingPongRtt {
                p50: 11.264,
                p90: 12.031,
                p99: 20.479,
                p999: 41.215,
                max: 98.303,
            },
            round_trips: 100_000,
        };
        let text = serde_json::to_string(&j).expect("serialising");
        let back: PingPongJson = serde_json::from_str(&text).expect("reading back");
        assert_eq!(back, j);
        // The line asv-pingpong prints, with the keys the bench does not use.
        let line = "{\"transport\":\"uds\",\"round_trips\":100000,\"warmup\":1000,\
                    \"payload_bytes\":64,\"elapsed_s\":1.231000,\"round_trips_per_s\":81234.5,\
                    \"rtt_us\":{\"p50\":11.264,\"p90\":12.031,\"p99\":20.479,\"p999\":41.215,\
                    \"max\":98.303}}";
        let printed: PingPongJson = serde_json::from_str(line).expect("asv-pingpong's line");
        assert_eq!(printed, j);
    }
}
