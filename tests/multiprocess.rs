//! `asv run` with real processes: lockstep and realtime logs equal the in-process simulation
//! byte for byte, concurrent runs do not see each other, no sample is lost, and Ctrl-C leaves
//! no process and no shared-memory file behind. Every run has its own iceoryx2 prefix, so
//! these tests run in parallel with each other and with the rest of the suite.

mod support;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use support::{alive, repo, repo_file, run_files, timing, KillOnDrop};

/// `asv simulate` into a fresh folder; returns the folder.
fn simulate(scenario: &str, controller: &str, duration: Option<&str>) -> tempfile::TempDir {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut args = vec![
        "simulate",
        scenario,
        "--controller",
        controller,
        "-q",
        "--out",
    ];
    let out = dir.path().to_str().expect("utf-8 path").to_string();
    args.push(&out);
    if let Some(d) = duration {
        args.extend(["--duration", d]);
    }
    let o = support::asv(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    dir
}

fn run_command(scenario: &str, controller: &str, out: &Path, extra: &[&str]) -> Command {
    let mut c = support::asv_command();
    c.args(["run", scenario, "--controller", controller, "-q", "--out"])
        .arg(out)
        .args(extra)
        .current_dir(repo())
        .stdin(Stdio::null());
    c
}

fn assert_same_file(a: &Path, b: &Path) {
    let x = std::fs::read(a).unwrap_or_else(|e| panic!("{}: {e}", a.display()));
    let y = std::fs::read(b).unwrap_or_else(|e| panic!("{}: {e}", b.display()));
    assert!(x == y, "{} and {} differ", a.display(), b.display());
}

#[test]
fn lockstep_logs_equal_the_in_process_simulation() {
    for scenario in ["config/circular.toml", "config/lemniscate.toml"] {
        for controller in ["pid", "fuzzy-pid"] {
            let sim = simulate(scenario, controller, None);
            let out = tempfile::tempdir().expect("temp dir");
            let o = run_command(scenario, controller, out.path(), &["--lockstep"])
                .output()
                .expect("asv run starts");
            assert!(
                o.status.success(),
                "{scenario} {controller}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            assert_same_file(&sim.path().join("log.csv"), &out.path().join("log.csv"));
            assert_same_file(
                &sim.path().join("metrics.json"),
                &out.path().join("metrics.json"),
            );
            let t = timing(out.path());
            assert_eq!(t["mode"], "lockstep");
            assert_eq!(t["ticks"], 10_000);
            assert_eq!(t["lost_samples"], 0);
            assert_eq!(t["deadline_misses"], 0);
            assert_eq!(t["rejected_commands"], 0);
            assert_eq!(t["loop_latency_us"]["samples"], 10_000);
            assert!(t["swaps"].as_array().expect("array").is_empty());
            // Host noise is recorded beside the loop's figures.
            let steal = t["host"]["steal_percent"].as_f64().expect("a number");
            assert!((0.0..=100.0).contains(&steal), "steal {steal} %");
            for p in ["plant", "controller", "reference", "supervisor"] {
                let n = &t["host"]["involuntary_context_switches"][p];
                assert!(n.is_u64(), "{p}: {n}");
            }
        }
    }
}

/// A successful lockstep run of `config/circular.toml` under PID for `seconds`: its folder
/// and `timing.json`.
fn lockstep_circular(seconds: &str) -> (tempfile::TempDir, serde_json::Value) {
    let out = tempfile::tempdir().expect("temp dir");
    let o = run_command(
        "config/circular.toml",
        "pid",
        out.path(),
        &["--lockstep", "--duration", seconds],
    )
    .output()
    .expect("asv run starts");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t = timing(out.path());
    (out, t)
}

/// 100,000 ticks in lockstep (the recorder drains every few ms while the loop runs far
/// faster): every row is written and not one sample is lost.
#[test]
fn a_long_lockstep_run_loses_no_sample() {
    let (out, t) = lockstep_circular("1000");
    assert_eq!(t["ticks"], 100_000);
    assert_eq!(t["lost_samples"], 0);
    assert_eq!(t["deadline_misses"], 0);
    assert_eq!(t["loop_latency_us"]["samples"], 100_000);
    let log = std::fs::read_to_string(out.path().join("log.csv")).expect("log.csv");
    assert_eq!(
        log.lines().count(),
        1 + 100_000,
        "header and one row per tick"
    );
}

/// A supervisor stopped (SIGSTOP) for 2 s mid-run, as a recorder starved of CPU is: the
/// lockstep plant waits for its drain mark (back-pressure) instead of overrunning the
/// 4096-sample buffers, which 2 s of this loop would fill several times over, so the run
/// still writes every tick and loses nothing.
#[test]
fn a_stalled_recorder_holds_the_lockstep_loop_back_instead_of_losing_samples() {
    const TICKS: usize = 50_000;
    let out = tempfile::tempdir().expect("temp dir");
    let mut cmd = run_command(
        "config/circular.toml",
        "pid",
        out.path(),
        &["--lockstep", "--duration", "500"],
    );
    cmd.stdout(Stdio::null()).stderr(Stdio::piped());
    let (mut guard, _prefix) = support::spawn_loop(&mut cmd);
    let sup = guard.0.as_ref().expect("the supervisor").id();
    // Rows reach the file in 64 KiB blocks: the first block means the loop is running.
    let partial = out.path().join("log.csv.partial");
    let size = || std::fs::metadata(&partial).map_or(0, |m| m.len());
    let deadline = Instant::now() + Duration::from_secs(120);
    while size() < 64 * 1024 {
        assert!(Instant::now() < deadline, "no rows were written");
        std::thread::sleep(Duration::from_millis(5));
    }
    support::kill(sup, libc::SIGSTOP);
    std::thread::sleep(Duration::from_secs(2));
    let rows_at_stop = std::fs::read_to_string(&partial)
        .expect("the partial log")
        .lines()
        .count();
    support::kill(sup, libc::SIGCONT);
    let child = guard.0.take().expect("the supervisor");
    let o = child.wait_with_output().expect("asv run ends");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        rows_at_stop < TICKS,
        "the stop came after the loop ({rows_at_stop} rows)"
    );
    let t = timing(out.path());
    assert_eq!(t["ticks"], TICKS);
    assert_eq!(t["lost_samples"], 0);
    assert_eq!(t["complete"], true);
    let log = std::fs::read_to_string(out.path().join("log.csv")).expect("log.csv");
    assert_eq!(
        log.lines().count(),
        1 + TICKS,
        "header and one row per tick"
    );
}

/// `timing.json` says where the time to tick 0 went: four phases, none negative, adding up
/// to the total (no threshold on any of them: the host decides those).
#[test]
fn the_startup_breakdown_is_recorded_and_consistent() {
    let (_out, t) = lockstep_circular("1");
    let u = &t["startup_ms"];
    let phase = |name: &str| {
        let v = u[name]
            .as_f64()
            .unwrap_or_else(|| panic!("startup_ms.{name}: {u}"));
        assert!(v >= 0.0, "startup_ms.{name} = {v}");
        v
    };
    let sum: f64 = ["spawn", "node_creation", "connection", "handshake"]
        .iter()
        .map(|p| phase(p))
        .sum();
    let total = phase("total");
    assert!(total > 0.0, "{u}");
    assert!(
        (sum - total).abs() <= 1e-6 * total,
        "phases {sum} ms, total {total} ms"
    );
    // Every process reported its milestones: creating a node and opening ports take time.
    assert!(phase("spawn") > 0.0, "{u}");
}

#[test]
fn concurrent_lockstep_runs_do_not_see_each_other() {
    let scenarios = [
        ("config/circular.toml", "fuzzy-pid"),
        ("config/lemniscate.toml", "pid"),
    ];
    let outs: Vec<tempfile::TempDir> = scenarios
        .iter()
        .map(|_| tempfile::tempdir().expect("temp dir"))
        .collect();
    let children: Vec<Child> = scenarios
        .iter()
        .zip(&outs)
        .map(|((s, c), out)| {
            run_command(s, c, out.path(), &["--lockstep"])
                .stderr(Stdio::piped())
                .spawn()
                .expect("asv run starts")
        })
        .collect();
    for (child, ((s, c), out)) in children.into_iter().zip(scenarios.iter().zip(&outs)) {
        let o = child.wait_with_output().expect("asv run ends");
        assert!(
            o.status.success(),
            "{s} {c}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let sim = simulate(s, c, None);
        assert_same_file(&sim.path().join("log.csv"), &out.path().join("log.csv"));
        assert_eq!(timing(out.path())["lost_samples"], 0);
    }
}

#[test]
fn realtime_run_keeps_every_tick() {
    let out = tempfile::tempdir().expect("temp dir");
    let started = Instant::now();
    let o = run_command(
        "config/lemniscate.toml",
        "fuzzy-pid",
        out.path(),
        &["--duration", "2"],
    )
    .output()
    .expect("asv run starts");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Paced in real time: 200 ticks of 10 ms cannot finish much faster than 2 s.
    assert!(started.elapsed() >= Duration::from_millis(1900));
    let t = timing(out.path());
    assert_eq!(t["mode"], "realtime");
    assert_eq!(t["ticks"], 200);
    assert_eq!(t["lost_samples"], 0);
    assert_eq!(t["wake_lateness_us"]["samples"], 200);
    let log = support::read_log(&out.path().join("log.csv"));
    assert_eq!(log.rows.len(), 200);
    assert!(log.rows.iter().enumerate().all(|(k, r)| r.tick == k as u64));
    let misses = t["deadline_misses"].as_u64().expect("count");
    let skipped = t["skipped_ticks"].as_u64().expect("count");
    let applied = t["loop_latency_us"]["samples"].as_u64().expect("count");
    assert_eq!(
        misses + skipped + applied,
        200,
        "every tick is either applied, a counted miss or a counted skip"
    );
    if misses == 0 && skipped == 0 {
        let sim = simulate("config/lemniscate.toml", "fuzzy-pid", Some("2"));
        assert_same_file(&sim.path().join("log.csv"), &out.path().join("log.csv"));
    }
}

#[test]
fn sigint_stops_everything_and_leaves_no_files() {
    let out = tempfile::tempdir().expect("temp dir");
    let child = run_command(
        "config/circular.toml",
        "pid",
        out.path(),
        &["--duration", "60"],
    )
    .stderr(Stdio::piped())
    .spawn()
    .expect("asv run starts");
    let sup = child.id();
    let mut guard = KillOnDrop(Some(child), Vec::new());
    // Wait until all three loop processes run and the loop has ticked for a while.
    let (kids, prefix) = support::wait_for_loop(sup, 3);
    guard.1 = kids.iter().map(|(p, _)| *p).collect();
    support::wait_until_listed(&prefix, Duration::from_secs(30));
    std::thread::sleep(Duration::from_millis(1500));
    assert!(
        !run_files(&prefix).is_empty(),
        "a running loop has shared-memory files"
    );

    // SAFETY: kill has no memory preconditions.
    unsafe { libc::kill(sup as i32, libc::SIGINT) };
    let signalled = Instant::now();
    let child = guard.0.take().expect("child present");
    let o = child.wait_with_output().expect("asv run ends");
    let took = signalled.elapsed();
    let stderr = String::from_utf8_lossy(&o.stderr);
    // 128 + SIGINT, as shells expect of a program stopped by Ctrl-C.
    assert_eq!(o.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("interrupted"), "{stderr}");
    assert!(took < Duration::from_secs(3), "shutdown took {took:?}");
    for (pid, cmd) in &kids {
        assert!(!alive(*pid), "child {pid} ({cmd}) survived");
    }
    assert_eq!(
        run_files(&prefix),
        Vec::<String>::new(),
        "files of run {prefix} left behind"
    );
    // The partial log was flushed: whole ticks from 0, well short of the 6000 asked for.
    let log = support::read_log(&out.path().join("log.csv"));
    assert!(
        log.rows.len() >= 50 && log.rows.len() < 6000,
        "{} rows",
        log.rows.len()
    );
    assert!(log.rows.iter().enumerate().all(|(k, r)| r.tick == k as u64));
    assert!(
        stderr.contains(&format!("partial log of {} ticks", log.rows.len())),
        "{stderr}"
    );
    // Both reports say the run is not whole, and count the rows the log holds.
    for f in ["metrics.json", "timing.json"] {
        let text = std::fs::read_to_string(out.path().join(f)).expect(f);
        let v: serde_json::Value = serde_json::from_str(&text).expect("JSON");
        assert_eq!(v["complete"], false, "{f}");
        assert_eq!(v["ticks"], log.rows.len() as u64, "{f}");
    }
    assert!(!out.path().join("log.csv.partial").exists());
    let _ = repo_file("config/circular.toml");
}
