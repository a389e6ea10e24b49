//! `asv bench --remote`: the loop with its controller ashore, over Zenoh on loopback, beside
//! Zenoh ping-pongs over the same link settings with the loop's payloads (`asv-bridge
//! pingpong`: a state's message out, a command's back), measured in the same bench run.
//!
//! The controller ashore is `asv join --controller pid`, the first controller of a run
//! started with `--wait-for-join`, so every tick of the run is commanded over Zenoh: the
//! realtime run's state→cmd and the lockstep run's ticks per second are the remote loop's.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use asv_controller::ControllerKind;

use super::{pingpong_row, ratio, row, BenchOptions, BenchRatio, BenchRow};
use crate::live::children::Program;
use crate::live::run::{self, remote::RemoteOptions, RunOptions};
use asv_run_folder::timing_json::Timing;

/// The remote loop's rows (loopback Zenoh, the controller ashore commanding every tick).
pub const ASHORE_REALTIME: &str = "loop realtime, ashore over Zenoh: state→cmd";
pub const ASHORE_LOCKSTEP: &str = "loop lockstep, ashore over Zenoh: state→cmd";

/// How long the bench waits for its run to be listed (it waits for the join after).
const LISTED_WITHIN: Duration = Duration::from_secs(20);

/// Rows, ratios and notes of the remote measurements.
#[derive(Debug, Default)]
pub struct RemoteRows {
    pub rows: Vec<BenchRow>,
    pub ratios: Vec<BenchRatio>,
    pub notes: Vec<String>,
}

/// Measures the remote loop and the Zenoh ping-pongs (see the module docs).
pub fn measure(opts: &BenchOptions, period_us: u64, paced_n: u64) -> Result<RemoteRows> {
    let mut out = RemoteRows::default();
    let bridge = match run::remote::find_bridge(&opts.bin_dir) {
        Ok(b) => b,
        Err(why) => {
            out.notes.push(format!("--remote: no remote rows: {why}"));
            return Ok(out);
        }
    };
    let paced = zenoh_pingpong(&bridge, paced_n, Some(period_us))?;
    let back_to_back = zenoh_pingpong(&bridge, opts.round_trips, None)?;
    let rt = remote_run(opts, &bridge, false)?;
    let ls = remote_run(opts, &bridge, true)?;
    let rt_row = BenchRow {
        name: String::new(),
        latency: rt.loop_latency_us,
        rate_per_s: None,
    };
    let ls_row = BenchRow {
        name: String::new(),
        latency: ls.loop_latency_us,
        rate_per_s: Some(ls.ticks_per_second),
    };
    out.rows.extend([
        row(ASHORE_REALTIME, rt_row),
        row(ASHORE_LOCKSTEP, ls_row),
        row(
            &format!("Zenoh ping-pong, every {period_us} µs: RTT"),
            paced.clone(),
        ),
        row("Zenoh ping-pong: RTT", back_to_back.clone()),
    ]);
    out.ratios.extend([
        ratio(
            &format!(
                "loop realtime ashore state→cmd p99 / Zenoh ping-pong every {period_us} µs p99"
            ),
            rt.loop_latency_us.p99,
            paced.latency.p99,
            "≤ 1.5",
            |r| r <= 1.5,
        ),
        ratio(
            "loop lockstep ashore ticks/s / Zenoh back-to-back ping-pong round trips/s",
            ls.ticks_per_second,
            back_to_back.rate_per_s.unwrap_or(0.0),
            "≥ 0.5",
            |r| r >= 0.5,
        ),
    ]);
    out.notes.push(format!(
        "remote: one realtime run ({:.0} s, {} deadline misses, steal {:.1} %) and one lockstep run, each with asv join --controller pid commanding every tick over Zenoh on loopback (four iceoryx2 hops and two Zenoh hops a round trip); the Zenoh ping-pongs are asv-bridge pingpong, two processes, the bridge's link settings",
        rt.wall_time_s, rt.deadline_misses, rt.host.steal_percent
    ));
    Ok(out)
}

/// `asv-bridge pingpong --json` of `round_trips`, paced every `period_us` or back to back.
fn zenoh_pingpong(bridge: &Program, round_trips: u64, period_us: Option<u64>) -> Result<BenchRow> {
    let mut cmd = bridge.command();
    cmd.args([
        "pingpong",
        "--json",
        "--round-trips",
        &round_trips.to_string(),
    ]);
    if let Some(p) = period_us {
        cmd.args(["--period-us", &p.to_string()]);
    }
    let o = cmd
        .stdin(Stdio::null())
        .output()
        .context("running asv-bridge pingpong")?;
    if !o.status.success() {
        return Err(anyhow!(
            "asv-bridge pingpong failed: {}",
            String::from_utf8_lossy(&o.stderr)
        ));
    }
    let mut r = pingpong_row(&o.stdout, "asv-bridge pingpong")?;
    // Paced, its rate is the period's, not the link's.
    if period_us.is_some() {
        r.rate_per_s = None;
    }
    Ok(r)
}

/// One run whose every tick is commanded by `asv join` over loopback Zenoh.
fn remote_run(opts: &BenchOptions, bridge: &Program, lockstep: bool) -> Result<Timing> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .context("finding a free loopback port")?
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let scenario = opts
        .scenario
        .clone()
        .with_duration(opts.duration)
        .map_err(|e| anyhow!("{e}"))?;
    let ro = RunOptions {
        scenario,
        controller: Some(ControllerKind::Pid),
        controller_bin: None,
        lockstep,
        rt_priority: None,
        bin_dir: opts.bin_dir.clone(),
        progress: false,
        no_spin: false,
        tuning: opts.tuning.clone(),
        remote: Some(RemoteOptions {
            listen: endpoint.clone(),
            credentials: None,
            bridge: bridge.clone(),
            first: true,
        }),
        out_dir: Default::default(),
    };
    let report = std::thread::scope(|s| -> Result<run::RunReport> {
        let running = s.spawn(|| run::run(&ro));
        let joined = listed_run(&running).and_then(|id| join(opts, &endpoint, &id));
        let report = running
            .join()
            .map_err(|_| anyhow!("the remote run panicked"))?;
        if let Ok(mut child) = joined {
            let _ = child.wait();
        }
        report
    })?;
    match report.failure {
        Some(f) => Err(anyhow!("the remote loop failed: {f}")),
        None => Ok(report.timing),
    }
}

/// The id of this process's run waiting for a join, once `asv status` would list it.
fn listed_run(
    running: &std::thread::ScopedJoinHandle<'_, Result<run::RunReport>>,
) -> Result<String> {
    let me = std::process::id();
    let give_up = Instant::now() + LISTED_WITHIN;
    while Instant::now() < give_up && !running.is_finished() {
        let found = crate::live::registry::list()
            .unwrap_or_default()
            .into_iter()
            .find(|s| s.pid == me && s.controller == "remote#1");
        if let Some(s) = found {
            return Ok(s.run);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Err(anyhow!(
        "the remote run was not listed within {LISTED_WITHIN:?}"
    ))
}

/// `asv join ENDPOINT --run ID --controller pid`, quiet; it leaves when the run ends.
fn join(opts: &BenchOptions, endpoint: &str, run: &str) -> Result<std::process::Child> {
    Command::new(std::env::current_exe().context("locating asv")?)
        .args([
            "join",
            endpoint,
            "--run",
            run,
            "--controller",
            "pid",
            "--bin-dir",
        ])
        .arg(&opts.bin_dir)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .context("starting asv join")
}
