//! A monitoring tool attaches to a running run with nothing but iceoryx2: the Python tap of
//! docs/protocol.md ("Attaching a monitoring tool") runs as it is written there, and every
//! loop data service has the subscriber slots that section promises.

mod support;

use std::io::Read;
use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use asv_ipc::samples::{AppliedSample, CommandSample, ReferenceSample, StateSample};
use asv_testkit::python;
use support::{asv_command, asv_run, read_log, repo, run_files, spawn_loop, KillOnDrop};

/// The section of docs/protocol.md whose Python block is the tap.
const SECTION: &str = "## Attaching a monitoring tool";

/// The taps that section promises beside the run's own worst case of subscribers.
const DOCUMENTED_TAPS: usize = 4;

/// How long the tap may take from its start to the final state of a 5 s run.
const TAP_TIMEOUT: Duration = Duration::from_secs(60);

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// A private temporary folder (tempfile makes them 0755 under umask 022).
fn private_dir() -> tempfile::TempDir {
    let d = tempfile::tempdir().expect("temp dir");
    std::fs::set_permissions(d.path(), std::fs::Permissions::from_mode(0o700)).expect("chmod");
    d
}

/// The first ```python block after the section's heading, as the reader copies it.
fn documented_tap() -> String {
    let doc = std::fs::read_to_string(repo().join("docs/protocol.md")).expect("docs/protocol.md");
    let section = doc
        .split_once(&format!("\n{SECTION}\n"))
        .unwrap_or_else(|| panic!("docs/protocol.md has no section {SECTION:?}"))
        .1;
    let section = section.split("\n## ").next().expect("the section");
    let code = section
        .split_once("\n```python\n")
        .unwrap_or_else(|| panic!("{SECTION:?} has no ```python block"))
        .1;
    code.split_once("\n```\n")
        .unwrap_or_else(|| panic!("{SECTION:?}: the python block is not closed"))
        .0
        .to_string()
        + "\n"
}

/// Removes every file of the run `prefix` when dropped (after the processes that made them,
/// which it drops first), also when the test fails.
struct RunFiles {
    prefix: String,
    processes: Option<KillOnDrop>,
}

impl Drop for RunFiles {
    fn drop(&mut self) {
        drop(self.processes.take());
        let _ = asv_ipc::remove_prefix_files(&self.prefix);
    }
}

/// The run ids `asv status --json` lists with its registry under `runtime`.
fn listed_runs(runtime: &Path) -> Vec<String> {
    let o = asv_command()
        .args(["status", "--json"])
        .current_dir(repo())
        .env("XDG_RUNTIME_DIR", runtime)
        .env_remove("RUST_LOG")
        .stdin(Stdio::null())
        .output()
        .expect("asv status starts");
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_default();
    json.as_array()
        .map(|a| {
            a.iter()
                .filter_map(|s| s["run"].as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn the_documented_tap_prints_every_state_of_a_realtime_run_from_where_it_attaches() {
    // Before the run starts: the first call may make the interpreter's environment (pip),
    // which can take longer than the whole run.
    let interpreter = python::python();
    let scratch = private_dir();
    let script = scratch.path().join("tap.py");
    std::fs::write(&script, documented_tap()).expect("writing the tap");
    let runtime = private_dir();
    let out = private_dir();
    let (run_guard, prefix) = spawn_loop(
        asv_run(&[
            "config/circular.toml",
            "--duration",
            "5",
            "--out",
            out.path().to_str().expect("UTF-8 temp path"),
        ])
        .env("XDG_RUNTIME_DIR", runtime.path()),
    );
    let mut run_files_guard = RunFiles {
        prefix: prefix.clone(),
        processes: Some(run_guard),
    };
    // The run id as the section says to find it.
    let deadline = Instant::now() + Duration::from_secs(30);
    let run = loop {
        if let Some(r) = listed_runs(runtime.path()).into_iter().next() {
            break r;
        }
        assert!(
            Instant::now() < deadline,
            "asv status never listed {prefix}"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(run, prefix);

    // Only the iceoryx2 package: not this repository's (no PYTHONPATH).
    let mut child = Command::new(interpreter)
        .arg(&script)
        .arg(&run)
        .current_dir(scratch.path())
        .env_remove("PYTHONPATH")
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the tap starts");
    let mut stdout = child.stdout.take().expect("stdout");
    let mut stderr = child.stderr.take().expect("stderr");
    let mut tap = KillOnDrop(Some(child), Vec::new());
    let read_out = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stdout.read_to_string(&mut s);
        s
    });
    let read_err = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr.read_to_string(&mut s);
        s
    });
    let deadline = Instant::now() + TAP_TIMEOUT;
    let status = loop {
        let c = tap.0.as_mut().expect("the tap");
        if let Some(status) = c.try_wait().expect("wait for the tap") {
            break status;
        }
        assert!(
            Instant::now() < deadline,
            "the tap did not reach the final state within {TAP_TIMEOUT:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let said = read_out.join().expect("stdout reader");
    let err = read_err.join().expect("stderr reader");
    assert!(
        status.success(),
        "the tap of {run} failed ({status}): {err}"
    );

    let o = guard_output(run_files_guard.processes.take().expect("asv run"));
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let t = support::timing(out.path());
    assert_eq!(t["ticks"], 500, "{t}");
    assert_eq!(t["lost_samples"], 0, "{t}");

    // `k x y psi` per state, every tick from where it attached to the final state (k = 500),
    // each the pose the run recorded for that tick, bit for bit.
    let states: Vec<(u64, [f64; 3])> = said
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            assert_eq!(f.len(), 4, "`k x y psi`: {l:?}");
            let num = |s: &str| s.parse::<f64>().unwrap_or_else(|e| panic!("{l:?}: {e}"));
            (
                f[0].parse().unwrap_or_else(|e| panic!("{l:?}: {e}")),
                [num(f[1]), num(f[2]), num(f[3])],
            )
        })
        .collect();
    assert!(
        states.len() >= 100,
        "the tap attached within the run's first 4 s: {} states\n{err}",
        states.len()
    );
    let ticks: Vec<u64> = states.iter().map(|(k, _)| *k).collect();
    if let Some(w) = ticks.windows(2).find(|w| w[1] != w[0] + 1) {
        panic!("a gap: tick {} after {} ({ticks:?})", w[1], w[0]);
    }
    assert_eq!(ticks.last(), Some(&500), "it ends at the final state");
    let log = read_log(&out.path().join("log.csv"));
    for (k, eta) in states.iter().filter(|(k, _)| *k < 500) {
        let row = &log.rows[*k as usize];
        assert_eq!(row.tick, *k);
        assert_eq!(*eta, row.get3(["x", "y", "psi"]), "tick {k}");
    }
    assert_eq!(
        run_files(&prefix),
        Vec::<String>::new(),
        "nothing of the run, the tap's node included, is left"
    );
}

/// Waits for the run to end; returns its output.
fn guard_output(mut guard: KillOnDrop) -> std::process::Output {
    guard
        .0
        .take()
        .expect("asv run")
        .wait_with_output()
        .expect("asv run ends")
}

/// Opens `n` subscribers of `T`'s service in `session`; how many it could.
fn subscribers<T: asv_ipc::Topic>(session: &asv_ipc::Session, n: usize) -> Vec<asv_ipc::Poller<T>> {
    (0..n).map_while(|_| session.poller::<T>(64).ok()).collect()
}

#[test]
fn every_loop_data_service_takes_the_documented_taps_beside_the_runs_worst_case() {
    // The run's worst case, as docs/protocol.md counts it: four controller instances (active,
    // standby, restarted, dead and not yet cleaned up), the plant or the reference, the
    // recorder.
    let run_own = 6;
    let want = run_own + DOCUMENTED_TAPS;
    let prefix = asv_ipc::unique_prefix("taps");
    let _files = RunFiles {
        prefix: prefix.clone(),
        processes: None,
    };
    let session = asv_ipc::Session::open(&prefix, "slots").expect("a session");
    let got = [
        (
            "asv/state",
            subscribers::<StateSample>(&session, want).len(),
        ),
        (
            "asv/reference",
            subscribers::<ReferenceSample>(&session, want).len(),
        ),
        (
            "asv/command",
            subscribers::<CommandSample>(&session, want).len(),
        ),
        (
            "asv/applied",
            subscribers::<AppliedSample>(&session, want).len(),
        ),
    ];
    drop(session);
    for (service, n) in got {
        assert_eq!(
            n, want,
            "{service}: {run_own} subscribers of the run and {DOCUMENTED_TAPS} taps"
        );
    }
    assert_eq!(asv_ipc::spec::TAP_SUBSCRIBERS, DOCUMENTED_TAPS);
}

/// `asv echo` is such a tap: attached to a realtime run from its start, it prints every state
/// from where it attaches to the final one, each tick once and in order, and exits 0 there;
/// `--count` stops early; the run loses no sample and misses nothing because of it.
#[test]
fn asv_echo_prints_every_state_to_the_final_one_and_the_run_loses_nothing() {
    let out = private_dir();
    let dir = out.path().join("run");
    let (run_guard, prefix) = spawn_loop(
        asv_run(&[
            "config/circular.toml",
            "--duration",
            "5",
            "--out",
            dir.to_str().expect("UTF-8 temp path"),
        ])
        .stdout(Stdio::null()),
    );
    let mut files = RunFiles {
        prefix: prefix.clone(),
        processes: Some(run_guard),
    };
    support::wait_until_listed(&prefix, Duration::from_secs(30));
    let mut echo = asv_command();
    echo.args(["echo", "state", "--json", "--run", &prefix])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let echo = KillOnDrop(Some(echo.spawn().expect("asv echo starts")), Vec::new());
    let applied = asv_command()
        .args(["echo", "applied", "--count", "5", "--run", &prefix])
        .output()
        .expect("asv echo applied");
    assert!(applied.status.success(), "{}", text(&applied.stderr));
    let lines = text(&applied.stdout);
    assert_eq!(lines.lines().count(), 5, "{lines}");
    assert!(lines.lines().all(|l| l.starts_with("k: ")), "{lines}");
    let o = guard_output(echo);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let states: Vec<serde_json::Value> = text(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    let ks: Vec<u64> = states.iter().map(|s| s["k"].as_u64().expect("k")).collect();
    assert!(ks.len() > 100, "{} states", ks.len());
    assert!(
        ks.windows(2).all(|w| w[1] == w[0] + 1),
        "each tick once, in order"
    );
    // 500 ticks: states 0 to 500, the last after the last command (log.csv: 500 rows).
    assert_eq!(*ks.last().expect("states"), 500, "to the final state");
    assert_eq!(states.last().expect("states")["final"], true);
    let run = guard_output(files.processes.take().expect("the run"));
    assert!(run.status.success(), "{}", text(&run.stderr));
    let t = support::timing(&dir);
    assert_eq!(t["lost_samples"], 0, "{t}");
    assert_eq!(read_log(&dir.join("log.csv")).rows.len(), 500);
}
