//! Controllers written in Python (`python/asv_node`, `examples/python/`) in the Rust loop,
//! across processes: the PID port commands what the Rust PID does, to the bit, on both
//! scenarios; it swaps into a realtime run and out again, and survives a SIGKILL with a
//! bumpless restart; it replays through `asv replay`; the numpy LQR example tracks, and
//! restarts continuing its integral after ten SIGKILLs in realtime and after a crash in
//! lockstep (the same bytes twice); the package's own tests pass under pytest; bad input is
//! refused with exit 2.
//!
//! The interpreter comes from `asv_testkit::python` (ASV_PYTHON, or a virtual environment the
//! tests make): without Python these tests fail and say what to install.

mod support;

use std::path::Path;
use std::process::{Command, Output};
use std::time::Duration;

use asv_testkit::python;
use support::{
    child_pid, jump_at, kill, largest_jump, read_log, repo, repo_file, rmse, run_files, timing,
    wait_for_controller, wait_for_loop,
};

const PID_PY: &str = "examples/python/pid_controller.py";
const LQR_PY: &str = "examples/python/lqr_controller.py";
/// The LQR that SIGKILLs itself before commanding tick 150 in its first life (a fixture).
const CRASHING_LQR_PY: &str = "tests/scripts/crashing_lqr.py";

fn utf8(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `asv ARGS` with the Python environment, from the repository root.
fn asv_py(args: &[&str]) -> Command {
    let mut c = support::asv_command();
    c.args(args)
        .current_dir(repo())
        .env_remove("RUST_LOG")
        .stdin(std::process::Stdio::null())
        .envs(python::env());
    c
}

/// `asv ARGS -q --out <temp>`, which must succeed; the folder.
fn record(args: &[&str]) -> tempfile::TempDir {
    let out = tempfile::tempdir().expect("temp dir");
    let o = asv_py(args)
        .args(["-q", "--out", utf8(out.path())])
        .output()
        .expect("asv starts");
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    out
}

/// The package's unit tests (the runtime against a fake of its ports, the scenario's
/// refusals, the PID port's properties, the payload layouts) under pytest.
#[test]
fn the_python_package_passes_its_own_tests() {
    let o = Command::new(python::python())
        .args([
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "python/tests",
        ])
        .current_dir(repo())
        .envs(python::env())
        .output()
        .expect("pytest starts");
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{said}{}", stderr(&o));
    assert!(said.contains(" passed"), "{said}");
    assert!(!said.contains("skipped"), "{said}");
}

/// Lockstep with the Python port of the PID commands exactly what the Rust PID does in
/// `asv simulate`: every `τ` of every tick, bit for bit, on both scenarios (10,000 ticks
/// each); so the plant's trajectory is the same too.
#[test]
fn the_python_pid_commands_what_the_rust_pid_does_to_the_bit() {
    for scenario in ["config/circular.toml", "config/lemniscate.toml"] {
        let py = record(&["run", scenario, "--lockstep", "--controller-bin", PID_PY]);
        let rust = record(&["simulate", scenario, "--controller", "pid"]);
        let (a, b) = (
            read_log(&py.path().join("log.csv")),
            read_log(&rust.path().join("log.csv")),
        );
        assert_eq!(a.rows.len(), 10_000, "{scenario}");
        assert_eq!(a.rows.len(), b.rows.len(), "{scenario}");
        let mut largest = 0.0f64;
        for (ra, rb) in a.rows.iter().zip(&b.rows) {
            assert_eq!(ra.controller, "py-pid#1");
            for c in ["tau_x", "tau_y", "tau_psi", "x", "y", "psi", "u", "v", "r"] {
                let (x, y) = (ra.get(c), rb.get(c));
                largest = largest.max((x - y).abs());
                assert_eq!(
                    x.to_bits(),
                    y.to_bits(),
                    "{scenario}: tick {}: {c} {x:?} (Python) vs {y:?} (Rust)",
                    ra.tick
                );
            }
        }
        assert_eq!(largest, 0.0);
    }
}

/// A realtime run: `asv swap --bin` to the Python PID, SIGKILL it (the supervisor restarts
/// the same binary), `asv swap pid` back. Every tick is recorded and no sample lost; the
/// log names the four instances in order; the swaps continue the command trajectory, and
/// the restart starts from the command the plant held.
#[test]
fn a_python_controller_swaps_in_and_out_of_a_realtime_run_and_restarts_bumplessly() {
    let out = tempfile::tempdir().expect("temp dir");
    let child = asv_py(&[
        "run",
        "config/circular.toml",
        "--duration",
        // Room for two Python start-ups on a busy machine (each 0.1–2 s) before the end.
        "20",
        "-q",
        "--out",
        utf8(out.path()),
    ])
    .stdout(std::process::Stdio::piped())
    .stderr(std::process::Stdio::piped())
    .spawn()
    .expect("asv run starts");
    let sup = child.id();
    let mut guard = support::KillOnDrop(Some(child), Vec::new());
    let (kids, prefix) = wait_for_loop(sup, 3);
    guard.1 = kids.iter().map(|(p, _)| *p).collect();
    support::wait_until_listed(&prefix, Duration::from_secs(30));
    std::thread::sleep(Duration::from_millis(800));
    let swap = |args: &[&str], said: &str| {
        let o = asv_py(args).output().expect("asv swap");
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success() && text.contains(said),
            "{args:?}: {text} {}",
            stderr(&o)
        );
    };
    swap(
        &["swap", "--bin", PID_PY, "--run", &prefix],
        "py-pid#2 active from tick",
    );
    std::thread::sleep(Duration::from_millis(1500));
    let victim = child_pid(sup, "pid_controller.py").expect("the Python controller runs");
    kill(victim, libc::SIGKILL);
    assert!(
        wait_for_controller(&prefix, "py-pid#3", Duration::from_secs(20)),
        "the Python controller was not restarted"
    );
    std::thread::sleep(Duration::from_millis(1500));
    swap(&["swap", "pid", "--run", &prefix], "pid#4 active from tick");
    let o = guard
        .0
        .take()
        .expect("child")
        .wait_with_output()
        .expect("the run ends");
    assert!(o.status.success(), "{}", stderr(&o));
    let t = timing(out.path());
    assert_eq!(
        (t["ticks"].as_u64(), t["lost_samples"].as_u64()),
        (Some(2000), Some(0)),
        "{t}"
    );
    assert_eq!(t["restarts"].as_array().expect("restarts").len(), 1, "{t}");
    let swaps: Vec<usize> = t["swaps"]
        .as_array()
        .expect("swaps")
        .iter()
        .map(|s| s["tick"].as_u64().expect("tick") as usize)
        .collect();
    assert_eq!(swaps.len(), 2, "{t}");
    let log = read_log(&out.path().join("log.csv"));
    assert!(log.rows.iter().enumerate().all(|(k, r)| r.tick == k as u64));
    let restart = log
        .rows
        .iter()
        .position(|r| r.controller == "py-pid#3")
        .expect("the restarted instance commands");
    let order = [
        (0, swaps[0], "pid#1"),
        (swaps[0], restart, "py-pid#2"),
        (restart, swaps[1], "py-pid#3"),
        (swaps[1], log.rows.len(), "pid#4"),
    ];
    for (from, to, name) in order {
        assert!(from < to, "{order:?}");
        assert!(
            log.rows[from..to].iter().all(|r| r.controller == name),
            "{name} should command ticks {from}..{to}"
        );
    }
    // The swaps continue the old trajectory: a change of the size of the ticks before.
    for k in swaps {
        let jump = jump_at(&log, k);
        let before = largest_jump(&log, k - 100, k);
        eprintln!(
            "swap at tick {k}: jump {jump:.6} N, largest of the 100 ticks before {before:.6} N"
        );
        assert!(jump <= 2.0 * before + 1e-9, "swap jump {jump} at tick {k}");
    }
    // The restart's first command is the one the plant held, and the law goes on from it.
    let jump = jump_at(&log, restart);
    let before = largest_jump(&log, restart - 100, restart);
    eprintln!(
        "restart at tick {restart}: jump {jump:.6} N, largest of the 100 ticks before {before:.6} N, deadline misses {}",
        t["deadline_misses"]
    );
    assert!(jump <= before + 1e-9, "restart jump {jump} at {restart}");
    assert!(run_files(&prefix).is_empty());
}

/// `asv replay` rebuilds a Python controller's commands through its script.
#[test]
fn a_python_run_replays_through_the_script_to_the_bit() {
    let run = record(&[
        "run",
        "config/lemniscate.toml",
        "--lockstep",
        "--duration",
        "5",
        "--controller-bin",
        PID_PY,
    ]);
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path().join("replayed");
    let o = asv_py(&[
        "replay",
        utf8(run.path()),
        "--controller-bin",
        PID_PY,
        "-q",
        "--out",
        utf8(&dir),
    ])
    .output()
    .expect("asv replay");
    assert!(o.status.success(), "{}", stderr(&o));
    let s: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("replay.json")).expect("replay.json"),
    )
    .expect("JSON");
    assert_eq!(s["identical_ticks"], 500, "{s}");
    assert_eq!(s["first_difference"], serde_json::Value::Null, "{s}");
}

/// The numpy LQR example is a real controller: deterministic in lockstep (two runs, the same
/// log), and on both shipped scenarios it tracks better than the paper's PID.
#[test]
fn the_numpy_lqr_example_is_deterministic_and_beats_the_paper_pid() {
    for scenario in ["config/circular.toml", "config/lemniscate.toml"] {
        let args = ["run", scenario, "--lockstep", "--controller-bin", LQR_PY];
        let (a, b) = (record(&args), record(&args));
        let (x, y) = (
            std::fs::read(a.path().join("log.csv")).expect("log"),
            std::fs::read(b.path().join("log.csv")).expect("log"),
        );
        assert!(x == y, "{scenario}: two lockstep runs differ");
        let log = read_log(&a.path().join("log.csv"));
        assert_eq!(log.rows.len(), 10_000);
        assert!(log.rows.iter().all(|r| r.controller == "lqr#1"));
        let pid = record(&["simulate", scenario, "--controller", "pid"]);
        let ((lqr_pos, lqr_psi), (pid_pos, pid_psi)) = (rmse(a.path()), rmse(pid.path()));
        eprintln!("{scenario}: LQR RMSE {lqr_pos:.6} m, {lqr_psi:.6} rad; PID {pid_pos:.6} m, {pid_psi:.6} rad");
        assert!(
            lqr_pos < pid_pos,
            "{scenario}: position {lqr_pos} vs PID {pid_pos}"
        );
        assert!(
            lqr_psi < pid_psi,
            "{scenario}: heading {lqr_psi} vs PID {pid_psi}"
        );
    }
}

/// Ten SIGKILLs of a Python law with integral action (the numpy LQR) in one realtime run: ten
/// restarts, each starting at the held command and continuing the failed instance's
/// integral (its own `lqr ` hand-over block), so no jump exceeds the largest per-tick change
/// of the 100 ticks before it.
#[test]
fn ten_sigkilled_python_controllers_with_integral_action_are_each_restarted_bumplessly() {
    let dir = tempfile::tempdir().expect("temp dir");
    let text = std::fs::read_to_string(repo_file("config/circular.toml"))
        .expect("circular.toml")
        .replace("max_restarts = 5", "max_restarts = 20");
    let scenario = dir.path().join("many-restarts.toml");
    std::fs::write(&scenario, text).expect("scenario written");
    let out = dir.path().join("out");
    let mut cmd = asv_py(&[
        "run",
        utf8(&scenario),
        // Room for eleven Python start-ups on a busy machine; SIGINT ends it after them.
        "--duration",
        "120",
        "--controller-bin",
        LQR_PY,
        "-q",
        "--out",
        utf8(&out),
    ]);
    cmd.stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped());
    let run = support::Running::spawn(cmd);
    support::restarts::ten_sigkills(run, &out, "lqr_controller.py", "lqr");
}

/// A lockstep crash of a Python law with integral action, the Python counterpart of
/// `a_lockstep_crash_of_a_law_with_integral_action_restarts_the_same_way_twice`: the numpy
/// LQR (its default `q_integral`) SIGKILLs itself before commanding tick 150 (the fixture
/// `tests/scripts/crashing_lqr.py`; the runtime has no fault injection), twice. Each time the
/// same bytes, one restart, 2000 rows, and `lqr#2` commands from tick 150 with the held
/// command, to the bit, then moves on ([`support::restarts::crash_at_150_twice`]).
///
/// Its restart continues the integral (`seed` with `lqr#1`'s block, then `resume`), which
/// the run without the crash shows: until tick 150 both logs are the same bytes; from there
/// the crashed run's `τ` never strays farther from the uncrashed one's than the held command
/// put it at the restart (9.5 mN here), and is back within 1 % of that by the last second.
/// Not to the bit: the held command is not what `lqr#1` would have commanded at 150, so the
/// trajectories part there. A restart that forgot the integral (the same law with `seed`
/// ignoring the block) fails both bounds, measured: 0.15 N away at tick 192, and 7.6 % of
/// the restart's offset in the last second.
#[test]
fn a_lockstep_crash_of_the_python_lqr_continues_its_integral_the_same_way_twice() {
    let args = |script| {
        [
            "run",
            "config/circular.toml",
            "--lockstep",
            "--duration",
            "20",
            "--controller-bin",
            script,
        ]
    };
    let crashed =
        support::restarts::crash_at_150_twice(|| record(&args(CRASHING_LQR_PY)), 2000, "lqr#2");
    let plain = record(&args(LQR_PY));
    let text = |d: &Path| std::fs::read_to_string(d.join("log.csv")).expect("log.csv");
    let (a, b) = (text(crashed.path()), text(plain.path()));
    // The header and ticks 0–149.
    let before = |t: &str| t.lines().take(151).collect::<Vec<_>>().join("\n");
    assert!(before(&a) == before(&b), "the runs differ before the crash");
    let (a, b) = (
        read_log(&crashed.path().join("log.csv")),
        read_log(&plain.path().join("log.csv")),
    );
    assert!(b.rows.iter().all(|r| r.controller == "lqr#1"));
    let apart = |k: usize| {
        ["tau_x", "tau_y", "tau_psi"]
            .iter()
            .map(|c| (a.rows[k].get(c) - b.rows[k].get(c)).abs())
            .fold(0.0, f64::max)
    };
    let at_restart = apart(150);
    let most = (151..2000).map(apart).fold(0.0, f64::max);
    let last_second = (1900..2000).map(apart).fold(0.0, f64::max);
    eprintln!(
        "τ apart from the uncrashed run: {at_restart:.3e} N at the restart, \
         at most {most:.3e} N after it, {last_second:.3e} N in the last second"
    );
    assert!(
        at_restart > 0.0,
        "tick 150 is what an uncrashed lqr#1 commands: no held command there"
    );
    assert!(
        most <= at_restart,
        "{most} N after the restart, {at_restart} N at it"
    );
    assert!(
        last_second <= 0.01 * at_restart,
        "{last_second} N in the last second, {at_restart} N at the restart"
    );
}

/// A Python controller given a bad scenario (as `asv swap --scenario` could) refuses it with
/// exit 2 and `file: key: reason`, and a bad weight of the LQR likewise.
#[test]
fn a_python_controller_refuses_bad_input_with_exit_2() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let text = std::fs::read_to_string(repo_file("config/circular.toml")).expect("scenario");
    for (script, old, new, want) in [
        (
            PID_PY,
            "tau_max = [20.0, 20.0, 5.0]",
            "tau_max = [20.0, 0.0, 5.0]",
            "controller.tau_max[1]: must be positive, got 0.0",
        ),
        (
            LQR_PY,
            "[external.feedback-linearization]",
            "[external.lqr]\nr = [1.0, -1.0, 1.0]\n\n[external.feedback-linearization]",
            "external.lqr.r[1]: must be positive, got -1.0",
        ),
    ] {
        assert!(text.contains(old), "{old}");
        let path = tmp.path().join("bad.toml");
        std::fs::write(&path, text.replacen(old, new, 1)).expect("write");
        let o = Command::new(repo_file(script))
            .args(["--prefix", "asv_python_refusal", "--scenario", utf8(&path)])
            .envs(python::env())
            .output()
            .expect("the script runs");
        let name = Path::new(script).file_name().expect("name");
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert_eq!(
            stderr(&o).trim_end(),
            format!(
                "{}: error: {}: {want}",
                name.to_string_lossy(),
                path.display()
            )
        );
    }
    assert!(run_files("asv_python_refusal").is_empty());
}
