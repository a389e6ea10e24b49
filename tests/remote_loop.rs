//! The loop across hosts: `asv join` runs a controller beside `asv-bridge shore` and
//! `asv swap --remote` hands it the loop of an `asv run --remote`. Here both "hosts" are
//! this machine (loopback, two iceoryx2 prefixes; `asv join` gives its mirror a prefix of
//! its own when the run is listed here). Every tick is logged, the hand-overs are bumpless,
//! a silent remote controller fails over to the local fallback, two controllers ashore never
//! both command a tick, and a lockstep run with its controller ashore logs what `asv
//! simulate` logs, byte for byte. The tests across two network namespaces are at the end.

mod support;

use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use support::{asv, asv_command, children_of, read_log, repo, timing, KillOnDrop, Running};

/// A port nobody listens on now.
fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("a free port");
    l.local_addr().expect("its address").port()
}

/// `asv join ENDPOINT --run RUN ARGS`, its stderr to a file of the test's folder (read by
/// [`stderr_of`]); killed, with its children, when the guard drops.
fn join(dir: &Path, endpoint: &str, run: &str, args: &[&str]) -> KillOnDrop {
    let log = std::fs::File::create(dir.join("join.err")).expect("join log");
    let child: Child = asv_command()
        .args(["join", endpoint, "--run", run])
        .args(args)
        .current_dir(repo())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .expect("asv join starts");
    KillOnDrop(Some(child), Vec::new())
}

fn stderr_of(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("join.err")).unwrap_or_default()
}

/// Waits until `asv join`'s stderr has `what` `n` times.
fn wait_said(dir: &Path, what: &str, n: usize, within: Duration) {
    let end = Instant::now() + within;
    while stderr_of(dir).matches(what).count() < n {
        assert!(
            Instant::now() < end,
            "asv join did not say {what:?} {n} times: {}",
            stderr_of(dir)
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// `asv swap --run RUN --remote NAME`, retried while the joined controller is not ready or
/// warm yet; its answer.
fn swap_remote(run: &str, name: &str) -> String {
    swap_remote_retrying(run, name, "try again")
}

/// `asv swap --run RUN --remote NAME`, retried for up to 30 s while the refusal says
/// `try again` or `also`; its answer.
fn swap_remote_retrying(run: &str, name: &str, also: &str) -> String {
    let end = Instant::now() + Duration::from_secs(30);
    loop {
        let o = asv(&["swap", "--run", run, "--remote", name]);
        let said = String::from_utf8_lossy(&o.stdout).to_string();
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        if o.status.success() {
            return said;
        }
        assert!(
            (err.contains("try again") || err.contains(also)) && Instant::now() < end,
            "swap --remote {name}: {err}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The pid of `asv join`'s bridge.
fn bridge_of(join: &KillOnDrop) -> u32 {
    let pid = join.0.as_ref().expect("asv join").id();
    let end = Instant::now() + Duration::from_secs(10);
    loop {
        let found = children_of(pid)
            .into_iter()
            .find(|(_, cmd)| cmd.contains("shore"));
        if let Some((p, _)) = found {
            return p;
        }
        assert!(Instant::now() < end, "no bridge under asv join");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A realtime run of `seconds` with `--remote` on a free loopback port, and `asv join
/// --controller pid --name shore` shadowing it: (test folder, run folder, run, join).
fn joined_run(seconds: &str) -> (tempfile::TempDir, std::path::PathBuf, Running, KillOnDrop) {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("run");
    let port = free_port();
    let listen = format!("listen=tcp/127.0.0.1:{port}");
    let o = out.to_str().expect("utf-8");
    let args = ["config/circular.toml", "--duration", seconds, "--out", o];
    let run = Running::start(&[&args[..], &["--remote", &listen]].concat());
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let name = ["--controller", "pid", "--name", "shore"];
    let joined = join(dir.path(), &endpoint, &run.prefix, &name);
    wait_said(dir.path(), "joined run", 1, Duration::from_secs(30));
    (dir, out, run, joined)
}

/// `asv simulate` of the same law and duration into `sim`: its log.csv is `out`'s, byte for
/// byte.
fn assert_logs_what_simulate_logs(out: &Path, sim: &Path, seconds: &str) {
    let o = sim.to_str().expect("utf-8");
    let s = asv(&[
        "simulate",
        "config/circular.toml",
        "--duration",
        seconds,
        "-q",
        "--out",
        o,
    ]);
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    let remote = std::fs::read(out.join("log.csv")).expect("log.csv");
    let local = std::fs::read(sim.join("log.csv")).expect("simulate's log.csv");
    assert_eq!(remote.len(), local.len(), "same length");
    assert!(remote == local, "log.csv differs from asv simulate's");
}

/// Two hosts, their shared scratch folder and a credentials file in it (0600): the path.
fn two_hosts() -> (support::hosts::Hosts, std::path::PathBuf, String) {
    use std::os::unix::fs::PermissionsExt;
    let hosts = support::hosts::Hosts::new();
    let scratch = hosts.scratch().to_path_buf();
    let creds = scratch.join("creds.txt");
    std::fs::write(&creds, "vessel:correct-horse\n").expect("credentials");
    std::fs::set_permissions(&creds, std::fs::Permissions::from_mode(0o600)).expect("chmod");
    let c = creds.to_str().expect("utf-8").to_string();
    (hosts, scratch, c)
}

/// `asv join tcp/A:7447 --run RUN --controller pid ARGS` in host B, stderr to `stderr`.
fn join_in(
    hosts: &support::hosts::Hosts,
    run: &str,
    args: &[&str],
    stderr: impl Into<Stdio>,
) -> support::hosts::HostChild {
    let endpoint = format!("tcp/{}:7447", hosts.a.addr());
    let mut cmd = asv_command();
    cmd.args(["join", &endpoint, "--run", run, "--controller", "pid"])
        .args(args)
        .current_dir(repo())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(stderr);
    hosts.b.spawn(&mut cmd)
}

fn assert_every_tick(out: &Path, ticks: usize) {
    let log = read_log(&out.join("log.csv"));
    assert_eq!(log.rows.len(), ticks, "every tick logged");
    let t = timing(out);
    assert_eq!(t["lost_samples"], 0, "{t}");
    assert_eq!(t["complete"], true, "{t}");
}

/// The jump at a hand-over is no larger than twice the largest change of the 100 ticks
/// before it (a bump would be orders of magnitude larger: tens of N against hundredths).
fn assert_bumpless(swap: &serde_json::Value) {
    let jump = swap["command_jump"].as_f64().expect("jump");
    let before = swap["largest_change_before"].as_f64().expect("before");
    assert!(jump <= 2.0 * before + 1e-9, "a bump: {swap}");
}

/// A joined controller shadows, takes the loop on `asv swap --remote`, and when every
/// process of its host dies the local fallback takes over within `remote.link_timeout`:
/// every tick is logged, both hand-overs are bumpless, and timing.json and run.json say so.
#[test]
fn a_controller_ashore_takes_the_loop_and_its_loss_fails_over_to_the_fallback() {
    let (_dir, out, run, joined) = joined_run("14");
    let said = swap_remote(&run.prefix, "shore");
    assert!(said.contains("pid#2 active from tick"), "{said}");
    std::thread::sleep(Duration::from_secs(2));
    // Every process of the shore at once: asv join, and with it its bridge and controller.
    drop(joined);
    let done = run.finish();
    let err = String::from_utf8_lossy(&done.stderr);
    assert_eq!(done.status.code(), Some(0), "{err}");
    assert_every_tick(&out, 1400);
    let t = timing(&out);
    let swaps = t["swaps"].as_array().expect("swaps");
    assert_eq!(swaps.len(), 2, "{t}");
    assert_eq!(
        (swaps[0]["from"].as_str(), swaps[0]["to"].as_str()),
        (Some("pid#1"), Some("pid#2"))
    );
    assert_eq!(swaps[1]["from"], "pid#2");
    assert_bumpless(&swaps[0]);
    assert_bumpless(&swaps[1]);
    let f = &t["failovers"][0];
    assert_eq!(
        (f["from"].as_str(), f["to"].as_str()),
        (Some("pid#2"), swaps[1]["to"].as_str())
    );
    assert!(
        f["cause"]
            .as_str()
            .is_some_and(|c| c.contains("link_timeout")),
        "{f}"
    );
    // Within the link timeout (0.5 s) and a few polls of noticing it.
    let lost_at = f["detected_at_tick"].as_u64().expect("tick");
    let took = swaps[1]["tick"].as_u64().expect("tick");
    assert!(took >= lost_at && took - lost_at <= 20, "{t}");
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).expect("run.json"))
            .expect("JSON");
    let causes: Vec<&str> = info["controller_timeline"]
        .as_array()
        .expect("timeline")
        .iter()
        .filter_map(|e| e["cause"].as_str())
        .collect();
    assert_eq!(causes, ["start", "swap", "failover"], "{info}");
    // The join crossed the link; the swap was asked on the vessel's host.
    assert_eq!(t["remote"]["forwarded"]["swap"], 1, "{t}");
}

/// Two controllers ashore, each beside its own `asv join` and bridge: the loop goes to the
/// first, then to the second. Never two writers: every tick has one controller, and the first
/// commands no tick once the second took over. The hand-over from the vessel's controller is
/// bumpless; the one between the two ashore resumes from the applied command (a shore does not
/// receive the other shore's commands: docs/remote.md, Not yet), so it is not judged here.
#[test]
fn between_two_controllers_ashore_each_tick_has_one_writer() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("run");
    let port = free_port();
    let listen = format!("listen=tcp/127.0.0.1:{port}");
    let o = out.to_str().expect("utf-8");
    let args = ["config/circular.toml", "--duration", "12", "--out", o];
    let run = Running::start(&[&args[..], &["--remote", &listen]].concat());
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut joins = Vec::new();
    for (name, kind) in [("one", "fuzzy-pid"), ("two", "pid")] {
        let d = dir.path().join(name);
        std::fs::create_dir(&d).expect("a folder per join");
        let args = ["--controller", kind, "--name", name];
        joins.push(join(&d, &endpoint, &run.prefix, &args));
        wait_said(&d, "joined run", 1, Duration::from_secs(30));
    }
    let said = swap_remote(&run.prefix, "one");
    assert!(said.contains("fuzzy-pid#"), "{said}");
    std::thread::sleep(Duration::from_secs(2));
    let said = swap_remote(&run.prefix, "two");
    assert!(said.contains("active from tick"), "{said}");
    let done = run.finish();
    let err = String::from_utf8_lossy(&done.stderr);
    assert_eq!(done.status.code(), Some(0), "{err}");
    drop(joins);
    assert_every_tick(&out, 1200);
    let t = timing(&out);
    let swaps = t["swaps"].as_array().expect("swaps");
    assert_eq!(swaps.len(), 2, "{t}");
    assert_bumpless(&swaps[0]);
    assert!(t["failovers"].is_null(), "no failover: {t}");
    let name = |i: usize| swaps[i]["to"].as_str().expect("to").to_string();
    let (first, second) = (name(0), name(1));
    assert!(
        first.starts_with("fuzzy-pid#") && second.starts_with("pid#"),
        "{t}"
    );
    let tick = |i: usize| swaps[i]["tick"].as_u64().expect("tick") as usize;
    let log = read_log(&out.join("log.csv"));
    fn writers(rows: &[support::Row]) -> Vec<&str> {
        let mut names: Vec<&str> = rows.iter().map(|r| r.controller.as_str()).collect();
        names.dedup();
        names
    }
    assert_eq!(writers(&log.rows[..tick(0)]), ["pid#1"]);
    assert_eq!(writers(&log.rows[tick(0)..tick(1)]), [first.as_str()]);
    assert_eq!(writers(&log.rows[tick(1)..]), [second.as_str()]);
}

/// The link goes quiet for 1.5 s (the shore's bridge stopped): the fallback takes over;
/// when the link is back, the remote controller finds itself superseded, `asv join` joins
/// again with a new epoch, and a second `asv swap --remote` hands it the loop again.
#[test]
fn after_a_failover_the_controller_ashore_rejoins_and_takes_the_loop_again() {
    let (dir, out, run, joined) = joined_run("16");
    swap_remote(&run.prefix, "shore");
    std::thread::sleep(Duration::from_secs(1));
    let bridge = bridge_of(&joined);
    support::kill(bridge, libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(1500));
    support::kill(bridge, libc::SIGCONT);
    wait_said(
        dir.path(),
        "joining again as a standby",
        1,
        Duration::from_secs(20),
    );
    wait_said(dir.path(), "joined run", 2, Duration::from_secs(30));
    let said = swap_remote(&run.prefix, "shore");
    assert!(said.contains("active from tick"), "{said}");
    let done = run.finish();
    let err = String::from_utf8_lossy(&done.stderr);
    assert_eq!(done.status.code(), Some(0), "{err}");
    drop(joined);
    assert_every_tick(&out, 1600);
    let t = timing(&out);
    let swaps = t["swaps"].as_array().expect("swaps");
    let tos: Vec<&str> = swaps.iter().filter_map(|s| s["to"].as_str()).collect();
    // pid#1 → shore (2) → fallback (3) → shore rejoined (4).
    assert_eq!(tos, ["pid#2", "pid#3", "pid#4"], "{t}");
    swaps.iter().for_each(assert_bumpless);
    assert_eq!(t["failovers"].as_array().map(Vec::len), Some(1), "{t}");
    // Never two writers: the superseded pid#2 came back with its stale commands, fenced by
    // its epoch; every tick has one controller, and pid#2 none after the failover.
    let log = read_log(&out.join("log.csv"));
    let failover = swaps[1]["tick"].as_u64().expect("tick") as usize;
    assert!(log.rows[failover..].iter().all(|r| r.controller != "pid#2"));
}

/// In lockstep, with the first controller ashore (`--wait-for-join`), the run logs exactly
/// what `asv simulate` logs for the same law.
#[test]
fn a_lockstep_run_with_its_controller_ashore_logs_what_simulate_logs() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("run");
    let port = free_port();
    let listen = format!("listen=tcp/127.0.0.1:{port}");
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let o = out.to_str().expect("utf-8");
    let run = Running::start(&[
        "config/circular.toml",
        "--duration",
        "30",
        "--lockstep",
        "--wait-for-join",
        "--out",
        o,
        "--remote",
        &listen,
    ]);
    let joined = join(dir.path(), &endpoint, &run.prefix, &["--controller", "pid"]);
    let done = run.finish();
    let err = String::from_utf8_lossy(&done.stderr);
    assert_eq!(
        done.status.code(),
        Some(0),
        "{err}\nasv join: {}",
        stderr_of(dir.path())
    );
    drop(joined);
    assert_logs_what_simulate_logs(&out, &dir.path().join("sim"), "30");
    let t = timing(&out);
    assert_eq!(t["deadline_misses"], 0, "{t}");
    assert_eq!(t["remote"]["refused"]["epoch"], 0, "{t}");
}

/// Two hosts (network namespaces with their own `/dev/shm` and `/tmp`, joined by a veth
/// pair): the run on A with credentials, `asv join` on B. The controller ashore takes the
/// loop on `asv swap --remote` asked on B, the link goes down for 3 s, the fallback on A
/// takes over within link_timeout, and every tick is logged; nothing crosses but the veth.
#[test]
fn across_two_hosts_a_dead_link_fails_over_to_the_fallback() {
    let (hosts, scratch, creds) = two_hosts();
    let (c, out) = (creds.as_str(), scratch.join("run"));
    let listen = format!("listen=tcp/{}:7447", hosts.a.addr());
    let o = out.to_str().expect("utf-8");
    let args = ["config/circular.toml", "--duration", "14", "--out", o];
    let run = hosts
        .a
        .running(&[&args[..], &["--remote", &listen, "--credentials", c]].concat());
    let log = std::fs::File::create(scratch.join("join.err")).expect("join log");
    let name = ["--name", "shore"];
    let _joined = join_in(
        &hosts,
        &run.prefix,
        &[&name[..], &["--credentials", c]].concat(),
        log,
    );
    wait_said(&scratch, "joined run", 1, Duration::from_secs(30));
    let end = Instant::now() + Duration::from_secs(30);
    // From the shore's host: its asv join listed the run there, and its bridge carries the
    // request to the vessel.
    loop {
        let o = hosts
            .b
            .asv(&["swap", "--run", &run.prefix, "--remote", "shore"]);
        if o.status.success() {
            break;
        }
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("try again") && Instant::now() < end, "{err}");
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_secs(2));
    hosts.set_link(false);
    std::thread::sleep(Duration::from_secs(3));
    hosts.set_link(true);
    let done = run.finish(Duration::from_secs(60));
    let err = String::from_utf8_lossy(&done.stderr);
    assert_eq!(done.status.code(), Some(0), "{err}");
    assert_every_tick(&out, 1400);
    let t = timing(&out);
    let swaps = t["swaps"].as_array().expect("swaps");
    assert!(swaps.len() >= 2, "{t}");
    swaps.iter().for_each(assert_bumpless);
    let f = &t["failovers"][0];
    assert_eq!(f["from"], "pid#2", "{t}");
    assert!(
        f["cause"]
            .as_str()
            .is_some_and(|c| c.contains("link_timeout")),
        "{f}"
    );
    print_timeline(&out, &t);
}

/// The failover's timeline, for the figures (`--nocapture`): the first tick of the stretch
/// the plant held its failsafe before the fallback's first command (the link's last good
/// tick + 1), the tick the supervisor saw the silence, and the fallback's first command
/// with its jump.
fn print_timeline(out: &Path, t: &serde_json::Value) {
    let f = &t["failovers"][0];
    let swaps = t["swaps"].as_array().map_or(&[][..], |s| &s[..]);
    let fallback = swaps.iter().find(|s| s["to"] == f["to"]).unwrap_or(f);
    let first_command = fallback["tick"].as_u64().unwrap_or(0);
    let timing = std::fs::read_to_string(out.join("timing.csv")).expect("timing.csv");
    let missed: std::collections::HashSet<u64> = timing
        .lines()
        .skip(1)
        .filter_map(|row| {
            let cols: Vec<&str> = row.split(',').collect();
            let tick = cols.first()?.parse().ok()?;
            (cols.get(6) != Some(&"applied")).then_some(tick)
        })
        .collect();
    let mut dropped = first_command;
    while dropped > 0 && missed.contains(&(dropped - 1)) {
        dropped -= 1;
    }
    eprintln!(
        "timeline: failsafe held from tick {dropped}; failover detected at tick {}; \
         fallback's first command at tick {first_command}, jump {} (largest change of the \
         100 ticks before {}); deadline misses {}",
        f["detected_at_tick"],
        fallback["command_jump"],
        fallback["largest_change_before"],
        t["deadline_misses"]
    );
}

/// A partition in the middle of a swap is refused, not half-done: with the shore's bridge
/// stopped (the link silent), `asv swap --remote` is refused at once and the loop stays
/// with the vessel's controller (no failover, no failsafe); once the link is back the same
/// standby takes the loop on the next request.
#[test]
fn a_swap_asked_while_the_link_is_down_is_refused_and_the_loop_stays() {
    let (_dir, out, run, joined) = joined_run("10");
    // The standby has shadowed for a while: it is ready and warm.
    std::thread::sleep(Duration::from_millis(500));
    let bridge = bridge_of(&joined);
    support::kill(bridge, libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(800));
    let o = asv(&["swap", "--run", &run.prefix, "--remote", "shore"]);
    support::kill(bridge, libc::SIGCONT);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("is the link up?"), "{err}");
    // Back: the same standby (never activated, so not superseded) takes the loop, once its
    // bridge has caught up (the first requests right after SIGCONT may still find the link
    // silent, as a user retrying after a partition would).
    let said = swap_remote_retrying(&run.prefix, "shore", "is the link up?");
    assert!(said.contains("pid#2 active from tick"), "{said}");
    let done = run.finish();
    let err = String::from_utf8_lossy(&done.stderr);
    assert_eq!(done.status.code(), Some(0), "{err}");
    drop(joined);
    assert_every_tick(&out, 1000);
    let t = timing(&out);
    let tos: Vec<&str> = t["swaps"]
        .as_array()
        .expect("swaps")
        .iter()
        .filter_map(|s| s["to"].as_str())
        .collect();
    assert_eq!(tos, ["pid#2"], "{t}");
    assert!(t["failovers"].is_null(), "no failover: {t}");
}

/// A run on A of `seconds` (and `extra` flags) commanded from tick 0 by `asv join` on B,
/// over the veth with credentials, to its end: the hosts (their scratch folder holds the
/// run folder `run`).
fn commanded_from_b(seconds: &str, extra: &[&str]) -> support::hosts::Hosts {
    let (hosts, scratch, creds) = two_hosts();
    let (c, out) = (creds.as_str(), scratch.join("run"));
    let listen = format!("listen=tcp/{}:7447", hosts.a.addr());
    let o = out.to_str().expect("utf-8");
    let args = ["config/circular.toml", "--duration", seconds, "--out", o];
    let remote = ["--wait-for-join", "--remote", &listen, "--credentials", c];
    let run = hosts.a.running(&[&args[..], extra, &remote[..]].concat());
    let _joined = join_in(&hosts, &run.prefix, &["--credentials", c], Stdio::null());
    let done = run.finish(Duration::from_secs(120));
    let err = String::from_utf8_lossy(&done.stderr);
    assert_eq!(done.status.code(), Some(0), "{err}");
    hosts
}

/// In lockstep across the two hosts (namespaces, veth, credentials), with its controller in
/// B from tick 0, the run logs exactly what `asv simulate` logs.
#[test]
fn across_two_hosts_a_lockstep_run_logs_what_simulate_logs() {
    let hosts = commanded_from_b("20", &["--lockstep"]);
    let scratch = hosts.scratch();
    assert_logs_what_simulate_logs(&scratch.join("run"), &scratch.join("sim"), "20");
}

/// A measurement, not a check of timing (`cargo test --release -p asv --test remote_loop
/// a_quiet_minute -- --ignored --nocapture`): a realtime minute across the two hosts with
/// its controller in B from tick 0. Every tick is logged; the misses and the loop's
/// latency are printed.
#[test]
#[ignore = "a 60 s measurement: run it on a quiet machine, in release"]
fn a_quiet_minute_across_two_hosts() {
    let hosts = commanded_from_b("60", &[]);
    let out = hosts.scratch().join("run");
    assert_every_tick(&out, 6000);
    let t = timing(&out);
    eprintln!(
        "a minute across two hosts: {} ticks, deadline misses {}, state→cmd {}, host {}",
        t["ticks"], t["deadline_misses"], t["loop_latency_us"], t["host"]
    );
}
