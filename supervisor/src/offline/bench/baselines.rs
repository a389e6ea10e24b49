//! The baselines the loop is judged against: `asv-pingpong` (iceoryx2 and a Unix socket, back
//! to back and paced) and `cyclictest`, each a child process, optionally under SCHED_FIFO.

use std::path::Path;
use std::process::Command;

use anyhow::{anyhow, Context, Result};
use serde::{Deserialize, Serialize};

use super::BenchRow;
use asv_run_folder::timing_json::LatencyStats;

/// The parts of `asv-pingpong --json`'s line the bench uses (other keys are ignored).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct PingPongJson {
    pub(super) round_trips_per_s: f64,
    pub(super) rtt_us: PingPongRtt,
    pub(super) round_trips: u64,
}

/// Round-trip time percentiles of a ping-pong, µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(super) struct PingPongRtt {
    pub(super) p50: f64,
    pub(super) p90: f64,
    pub(super) p99: f64,
    pub(super) p999: f64,
    pub(super) max: f64,
}

pub(super) fn pingpong(
    bin_dir: &Path,
    transport: &str,
    extra: &[String],
    rt: Option<i32>,
) -> Result<BenchRow> {
    let program = crate::live::children::Program::find(bin_dir, "asv-pingpong")?;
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
pub(super) fn cyclictest(
    interval_us: u64,
    loops: u64,
    rt: Option<i32>,
) -> Result<Option<BenchRow>> {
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
pub(super) fn fifo_permitted() -> bool {
    Command::new("chrt")
        .args(["-f", "1", "true"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// The ping-pongs paced at the tick period, like the loop.
pub(super) struct Paced {
    pub(super) uds: BenchRow,
    pub(super) iox: BenchRow,
}

/// Runs them, under `--rt-priority` where given.
pub(super) fn paced(ctx: &super::Ctx<'_>) -> Result<Paced> {
    let args = [
        "--round-trips".to_string(),
        ctx.paced_n.to_string(),
        "--warmup".into(),
        "10".into(),
        "--interval-us".into(),
        ctx.period_us.to_string(),
    ];
    let (bin, rt) = (&ctx.opts.bin_dir, ctx.opts.rt_priority);
    Ok(Paced {
        uds: pingpong(bin, "uds", &args, rt)?,
        iox: pingpong(bin, "iox-block", &args, rt)?,
    })
}
