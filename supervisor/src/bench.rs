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
    let bin = bin_dir.join("asv-pingpong");
    let mut cmd = match rt {
        Some(p) => {
            let mut c = Command::new("chrt");
            c.args(["-f", &p.to_string()]).arg(&bin);
            c
        }
        None => Command::new(&bin),
    };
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
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .rev()
        .find(|l| l.trim_start().starts_with('{'))
        .ok_or_else(|| anyhow!("asv-pingpong printed no JSON"))?;
    let j: PingPongJson = serde_json::from_str(line).context("parsing asv-pingpong --json")?;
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
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| {
            c.lines().find_map(|l| {
                l.strip_prefix("model name")
                    .map(|m| m.trim_start_matches([' ', '\t', ':']).to_string())
            })
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map(|s| s.trim().to_string())
        .unwrap_or_default();
    format!("{cpu}, {cores} cores, Linux {kernel}")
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

fn row(name: &str, mut r: BenchRow) -> BenchRow {
    r.name = name.to_string();
    r
}

fn ratio(name: &str, ours: f64, base: f64, goal: &str, met: impl Fn(f64) -> bool) -> BenchRatio {
    let r = if base > 0.0 { ours / base } else { f64::NAN };
    BenchRatio {
        name: name.to_string(),
        ratio: r,
        goal: goal.to_string(),
        met: met(r),
    }
}

/// Runs the whole suite.
pub fn bench(opts: &BenchOptions, mut progress: impl FnMut(&str)) -> Result<BenchReport> {
    let s = &opts.scenario;
    let period_us = (s.dt * 1e6).round() as u64;
    let cpu_before = crate::host::CpuTimes::now();
    let mut notes = Vec::new();
    let mut rows = Vec::new();
    // SCHED_FIFO only where ticks are paced: spinning FIFO processes in lockstep would
    // starve everyone else on a 2-core machine.
    let run_opts = |scenario: Scenario, lockstep: bool, no_spin: bool| RunOptions {
        scenario,
        controller: Some(ControllerKind::Pid),
        controller_bin: None,
        lockstep,
        rt_priority: if lockstep { None } else { opts.rt_priority },
        bin_dir: opts.bin_dir.clone(),
        progress: false,
        no_spin,
        fault: None,
        tuning: opts.tuning.clone(),
    };

    progress("realtime loop");
    let rt_scenario = s
        .clone()
        .with_duration(opts.duration)
        .map_err(|e| anyhow!("{e}"))?;
    let rt = run::run(&run_opts(rt_scenario, false, false))?;
    if let Some(f) = &rt.failure {
        return Err(anyhow!("realtime loop failed: {f}"));
    }
    let t = &rt.timing;
    if t.deadline_misses > 0 {
        notes.push(format!(
            "realtime loop: {} deadline misses",
            t.deadline_misses
        ));
    }
    rows.push(BenchRow {
        name: "loop realtime: wake-up lateness".into(),
        latency: t.wake_lateness_us,
        rate_per_s: None,
    });
    rows.push(BenchRow {
        name: "loop realtime: state→cmd".into(),
        latency: t.loop_latency_us,
        rate_per_s: Some(t.ticks_per_second),
    });
    let rt_wake = t.wake_lateness_us;
    let rt_loop = t.loop_latency_us;
    let rt_switches = t.host.involuntary_context_switches;

    progress("lockstep loops and back-to-back ping-pongs");
    let n = opts.round_trips.to_string();
    let back_to_back = [
        "--round-trips".to_string(),
        n,
        "--warmup".into(),
        "1000".into(),
    ];
    let mut reps: [Vec<BenchRow>; 5] = Default::default();
    for _ in 0..opts.repetitions.max(1) {
        for (i, no_spin) in [(0, false), (1, true)] {
            let r = run::run(&run_opts(s.clone(), true, no_spin))?;
            if let Some(f) = &r.failure {
                return Err(anyhow!("lockstep loop failed: {f}"));
            }
            reps[i].push(BenchRow {
                name: String::new(),
                latency: r.timing.loop_latency_us,
                rate_per_s: Some(r.timing.ticks_per_second),
            });
        }
        for (i, t) in [(2, "iox-block"), (3, "iox-spin"), (4, "uds")] {
            reps[i].push(pingpong(&opts.bin_dir, t, &back_to_back, None)?);
        }
    }
    let [ls_spin, ls_block, iox_block, iox_spin, uds] = reps.map(median_by_rate);
    let lockstep_rates = [
        ls_spin.rate_per_s.unwrap_or(0.0),
        ls_block.rate_per_s.unwrap_or(0.0),
    ];
    rows.push(row("loop lockstep (spin-then-block): state→cmd", ls_spin));
    rows.push(row("loop lockstep (blocking): state→cmd", ls_block));
    let paced_n = ((opts.duration * 1e6) / period_us as f64).round().max(10.0) as u64;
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

    progress("cyclictest");
    let ct = cyclictest(period_us, paced_n, opts.rt_priority)?;
    match &ct {
        Some(c) => rows.push(row(
            &format!("cyclictest -i {period_us}: wake-up latency"),
            c.clone(),
        )),
        None => notes.push(
            "cyclictest is not installed (Debian package rt-tests): no timer baseline".into(),
        ),
    }

    let mut ratios = vec![
        ratio(
            "loop realtime state→cmd p99 / iceoryx2 blocking ping-pong p99",
            rt_loop.p99,
            iox_block.latency.p99,
            "≤ 2",
            |r| r <= 2.0,
        ),
        ratio(
            "loop realtime state→cmd p99 / unix-socket ping-pong p99",
            rt_loop.p99,
            uds.latency.p99,
            "< 1",
            |r| r < 1.0,
        ),
        ratio(
            &format!(
                "loop realtime state→cmd p99 / unix-socket ping-pong every {period_us} µs p99"
            ),
            rt_loop.p99,
            uds_paced.latency.p99,
            "< 1",
            |r| r < 1.0,
        ),
        ratio(
            "loop lockstep (spin) ticks/s / iceoryx2 blocking ping-pong round trips/s",
            lockstep_rates[0],
            iox_block.rate_per_s.unwrap_or(0.0),
            "ticks/s ≥ 100,000",
            |_| lockstep_rates[0] >= 100_000.0,
        ),
        ratio(
            "loop lockstep (blocking) ticks/s / iceoryx2 blocking ping-pong round trips/s",
            lockstep_rates[1],
            iox_block.rate_per_s.unwrap_or(0.0),
            "≥ 0.8",
            |r| r >= 0.8,
        ),
    ];
    if let Some(c) = &ct {
        ratios.push(ratio(
            "loop wake-up lateness p99.9 / cyclictest p99.9",
            rt_wake.p999,
            c.latency.p999,
            "≤ 1.25",
            |r| r <= 1.25,
        ));
    }
    let policy = match opts.rt_priority {
        Some(p) => format!(
            "SCHED_FIFO {p} (where permitted) for the paced measurements; lockstep and back-to-back runs use SCHED_OTHER"
        ),
        None => "SCHED_OTHER".into(),
    };
    notes.push(format!(
        "lockstep loops and back-to-back ping-pongs: median-rate run of {} interleaved repetitions",
        opts.repetitions.max(1)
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
