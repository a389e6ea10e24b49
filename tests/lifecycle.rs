//! The life and death of a run's processes: a refused swap is never restarted and frees the
//! swap slot at once; nothing a controller starts outlives it, however the run ends; a
//! controller that quits with code 0 while it is in command is restarted at once. Every
//! run here uses its own prefix, and a guard kills whatever a failing test left running.

mod support;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use support::{alive, asv, asv_run, kill, run_files, timing, Running};

/// How long a process may take to disappear once it should (a loaded host).
const GONE_WITHIN: Duration = Duration::from_secs(10);

/// A private folder with an executable shell script `name` of `body` (after `#!/bin/sh`).
fn script(dir: &Path, name: &str, body: &str) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let path = dir.join(name);
    std::fs::write(&path, format!("#!/bin/sh\n{body}\n")).expect("script written");
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o700)).expect("chmod");
    path
}

/// The pid a script wrote to `file`, once it has (bounded).
fn pid_in(file: &Path) -> u32 {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        if let Some(pid) = std::fs::read_to_string(file)
            .ok()
            .and_then(|t| t.trim().parse().ok())
        {
            return pid;
        }
        assert!(
            Instant::now() < deadline,
            "{} never written",
            file.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits until `pid` is gone; fails after [`GONE_WITHIN`].
fn assert_gone(pid: u32, what: &str) {
    let deadline = Instant::now() + GONE_WITHIN;
    while alive(pid) {
        assert!(Instant::now() < deadline, "{what} (pid {pid}) outlived it");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Kills `pids` when dropped (the test's own stray processes, should it fail).
struct Strays(Vec<u32>);

impl Drop for Strays {
    fn drop(&mut self) {
        for p in &self.0 {
            kill(*p, libc::SIGKILL);
        }
    }
}

/// A controller binary that never says ready: it ignores SIGTERM and leaves a child
/// (`sleep`, which inherits the ignored SIGTERM) whose pid it writes to `pid_file`.
fn never_ready(dir: &Path, pid_file: &Path) -> PathBuf {
    script(
        dir,
        "never-ready.sh",
        &format!(
            "trap '' TERM\nsleep 1000 &\necho $! > '{}'\nwhile :; do sleep 1; done",
            pid_file.display()
        ),
    )
}

fn run_args<'a>(out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec!["config/circular.toml"];
    a.extend_from_slice(extra);
    a.extend(["--out", out.to_str().expect("utf-8 path")]);
    a
}

/// A swap to a binary that never becomes ready is refused after its time-out; the
/// candidate's whole group is killed (also its child that ignores SIGTERM); it is never
/// restarted nor counted; the next swap is served at once; the run completes cleanly.
#[test]
fn a_refused_swap_is_never_restarted_and_frees_the_swap_slot_at_once() {
    let dir = tempfile::tempdir().expect("temp dir");
    let pid_file = dir.path().join("sleep.pid");
    let bad = never_ready(dir.path(), &pid_file);
    let out = dir.path().join("run");
    let run = Running::start(&run_args(&out, &["--duration", "25"]));
    let prefix = run.prefix.clone();
    let t = Instant::now();
    let o = asv(&[
        "swap",
        "--run",
        &prefix,
        "--bin",
        bad.to_str().expect("utf-8"),
    ]);
    let said = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "refused: {said}");
    assert!(said.contains("did not become ready"), "{said}");
    let sleep = pid_in(&pid_file);
    let _strays = Strays(vec![sleep]);
    assert_gone(sleep, "the refused candidate's child");
    // The slot is free: the next swap is served, not answered "in progress".
    let o = asv(&["swap", "fuzzy-pid", "--run", &prefix]);
    assert!(
        o.status.success(),
        "the next swap: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(t.elapsed() < Duration::from_secs(24), "the run is still on");
    let o = run.finish();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(!err.contains("restarting"), "{err}");
    let t = timing(&out);
    assert_eq!(t["restarts"].as_array().map(Vec::len), Some(0), "{t}");
    let log = support::read_log(&out.join("log.csv"));
    assert_eq!(log.rows.len(), 2500, "every tick");
    assert!(run_files(&prefix).is_empty(), "{:?}", run_files(&prefix));
}

/// A swap candidate that dies at start (a Python script missing a module, say) is refused,
/// and the refusal tells the caller of `asv swap` the candidate's own last line: it used to
/// say only "ended with exit code 1", the traceback reaching the supervisor's terminal only.
#[test]
fn a_refused_swap_tells_its_caller_what_the_candidate_said_last() {
    let dir = tempfile::tempdir().expect("temp dir");
    let bad = script(
        dir.path(),
        "no-numpy.sh",
        "echo 'Traceback (most recent call last):' >&2\n\
         echo \"ModuleNotFoundError: No module named 'numpy'\" >&2\nexit 1",
    );
    let out = dir.path().join("run");
    let run = Running::start(&run_args(&out, &["--duration", "20"]));
    let o = asv(&[
        "swap",
        "--run",
        &run.prefix,
        "--bin",
        bad.to_str().expect("utf-8"),
    ]);
    let said = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "refused: {said}");
    assert!(
        said.contains("ended with exit code 1: ModuleNotFoundError: No module named 'numpy'"),
        "{said}"
    );
    kill(run.sup, libc::SIGINT);
    let o = run.finish();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("[controller#2] ModuleNotFoundError"),
        "prefixed: {err}"
    );
}

/// `--controller-bin` that forks (`sleep 300 &`) and then becomes the real controller: its
/// child is gone when the run ends, in lockstep and after a SIGKILL of the supervisor.
#[test]
fn a_controllers_own_children_never_outlive_the_run() {
    let dir = tempfile::tempdir().expect("temp dir");
    let controller = support::process_binaries().join("asv-controller");
    for (i, lockstep) in [true, false].into_iter().enumerate() {
        let pid_file = dir.path().join(format!("sleep-{i}.pid"));
        let bin = script(
            dir.path(),
            &format!("forking-{i}.sh"),
            &format!(
                "sleep 300 &\necho $! > '{}'\nexec '{}' \"$@\"",
                pid_file.display(),
                controller.display()
            ),
        );
        let out = dir.path().join(format!("run-{i}"));
        let mut extra = vec![
            "--controller-bin",
            bin.to_str().expect("utf-8"),
            "--controller",
            "pid",
        ];
        if lockstep {
            extra.extend(["--lockstep", "--duration", "2"]);
            let o = asv_run(&run_args(&out, &extra)).output().expect("asv run");
            let sleep = pid_in(&pid_file);
            let _strays = Strays(vec![sleep]);
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            assert_gone(sleep, "the controller's child after the run");
        } else {
            extra.extend(["--duration", "30"]);
            let mut run = Running::start(&run_args(&out, &extra));
            let sleep = pid_in(&pid_file);
            let _strays = Strays(vec![sleep]);
            kill(run.sup, libc::SIGKILL);
            let _ = run.guard.0.take().expect("the supervisor").wait();
            let after = "the controller's child after a SIGKILL of the supervisor";
            assert_gone(sleep, after);
            for (pid, cmd) in &run.kids {
                assert_gone(*pid, cmd);
            }
        }
    }
}

/// A swap's candidate waiting to become ready when the supervisor is SIGKILLed: it and its
/// child (which ignores SIGTERM) are gone too.
#[test]
fn a_waiting_swap_candidate_and_its_child_die_with_the_supervisor() {
    let dir = tempfile::tempdir().expect("temp dir");
    let pid_file = dir.path().join("sleep.pid");
    let bad = never_ready(dir.path(), &pid_file);
    let out = dir.path().join("run");
    let mut run = Running::start(&run_args(&out, &["--duration", "30"]));
    let (sup, prefix) = (run.sup, run.prefix.clone());
    let bin = bad.to_str().expect("utf-8").to_string();
    let swap = std::thread::spawn(move || asv(&["swap", "--run", &prefix, "--bin", &bin]));
    let sleep = pid_in(&pid_file);
    let _strays = Strays(vec![sleep]);
    let candidate = support::children_of(sup)
        .into_iter()
        .find(|(_, c)| c.contains("never-ready.sh"))
        .map(|(p, _)| p)
        .expect("the candidate runs");
    kill(sup, libc::SIGKILL);
    let _ = run.guard.0.take().expect("the supervisor").wait();
    assert_gone(candidate, "the swap's candidate");
    assert_gone(sleep, "the candidate's child");
    let o = swap.join().expect("asv swap returns");
    assert!(!o.status.success(), "no swap without a supervisor");
}

/// A controller that exits with code 0 in the middle of the run (neither superseded nor at
/// the end) is a failure seen at once: restarted by the restart policy, with a handful of
/// missed deadlines, not the hang time-out's hundred.
#[test]
fn a_controller_that_exits_0_mid_run_is_restarted_at_once() {
    let dir = tempfile::tempdir().expect("temp dir");
    let controller = support::process_binaries().join("asv-controller");
    let marker = dir.path().join("first-launch-done");
    // The first launch commands for 2 s, then its controller dies and it exits 0; its
    // replacement runs to the end.
    let bin = script(
        dir.path(),
        "quits.sh",
        &format!(
            "if [ -e '{m}' ]; then exec '{c}' \"$@\"; fi\n: > '{m}'\n'{c}' \"$@\" &\nsleep 2\nkill -9 $!\nexit 0",
            m = marker.display(),
            c = controller.display()
        ),
    );
    let out = dir.path().join("run");
    let extra = [
        "--controller-bin",
        bin.to_str().expect("utf-8"),
        "--controller",
        "pid",
        "--duration",
        "6",
    ];
    let o = asv_run(&run_args(&out, &extra)).output().expect("asv run");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let t = timing(&out);
    let restarts = t["restarts"].as_array().expect("restarts");
    assert_eq!(restarts.len(), 1, "{t}");
    let reason = restarts[0]["reason"].as_str().unwrap_or_default();
    assert!(reason.contains("code 0"), "{reason}");
    // Seen within a few polls of the quitting instance's last command, not after the hang
    // time-out (realtime.hang_timeout = 1 s: 100 ticks).
    let ticks = support::read_timing(&out.join("timing.csv"));
    assert_eq!(ticks.len(), 600, "every tick");
    let last_command = ticks
        .iter()
        .filter(|k| k.verdict == asv_run_folder::record::Verdict::Applied && k.epoch == 1)
        .map(|k| k.tick)
        .max()
        .expect("the first instance commanded");
    let restart = restarts[0]["tick"].as_u64().expect("restart tick");
    assert!(
        restart < last_command + 50,
        "restart at tick {restart}, the quitting instance's last command at {last_command}"
    );
}

/// SIGHUP (a closed terminal, a dropped SSH session) stops a realtime run as Ctrl-C does:
/// exit 129, the partial log under its final names beside timing.json and metrics.json, no
/// `.partial` file, nothing left in shared memory.
#[test]
fn sighup_stops_a_run_as_ctrl_c_does_and_keeps_its_log() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("run");
    let run = Running::start(&run_args(&out, &["--duration", "30"]));
    let prefix = run.prefix.clone();
    std::thread::sleep(Duration::from_millis(1500));
    kill(run.sup, libc::SIGHUP);
    let o = run.finish();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(129), "{err}");
    assert!(err.contains("SIGHUP"), "{err}");
    let names: Vec<String> = std::fs::read_dir(&out)
        .expect("the run folder")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!names.iter().any(|n| n.ends_with(".partial")), "{names:?}");
    let log = support::read_log(&out.join("log.csv"));
    assert!(log.rows.len() > 50, "{} rows", log.rows.len());
    let ticks = support::read_timing(&out.join("timing.csv"));
    assert_eq!(
        ticks.len(),
        log.rows.len(),
        "timing.csv has the log's ticks"
    );
    assert_eq!(timing(&out)["complete"], false);
    let metrics: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("metrics.json")).expect("metrics.json"),
    )
    .expect("metrics.json is JSON");
    assert!(metrics.is_object(), "{metrics}");
    assert!(run_files(&prefix).is_empty(), "{:?}", run_files(&prefix));
}

/// `asv stop --run ID` from another process stops a run as Ctrl-C at its terminal does: the
/// supervisor exits 130 with the partial log under its final names, timing.json says
/// incomplete, nothing is left in shared memory, and the caller exits 0 once the run is gone.
#[test]
fn asv_stop_ends_a_run_as_ctrl_c_does_and_returns_0() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("run");
    let run = Running::start(&run_args(&out, &["--duration", "30"]));
    let prefix = run.prefix.clone();
    std::thread::sleep(Duration::from_millis(1500));
    let stop = asv(&["stop", "--run", &prefix]);
    let said = String::from_utf8_lossy(&stop.stdout);
    assert_eq!(
        stop.status.code(),
        Some(0),
        "{said}{}",
        String::from_utf8_lossy(&stop.stderr)
    );
    assert!(said.starts_with(&format!("{prefix}: stopped")), "{said}");
    // The supervisor has exited (a zombie until this test reaps it) when asv stop returns.
    let stat = std::fs::read_to_string(format!("/proc/{}/stat", run.sup)).unwrap_or_default();
    let state = stat.rsplit_once(") ").map(|(_, rest)| &rest[..1]);
    assert!(matches!(state, None | Some("Z")), "{stat}");
    let o = run.finish();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(err.contains("partial log of"), "{err}");
    // One error line, the supervisor's: the processes it stopped say nothing (Ctrl-C
    // printed four, two of them interleaved mid-line).
    let errors: Vec<&str> = err.lines().filter(|l| l.contains("error:")).collect();
    assert_eq!(errors.len(), 1, "{err}");
    assert!(errors[0].starts_with("error: interrupted"), "{err}");
    let names: Vec<String> = std::fs::read_dir(&out)
        .expect("the run folder")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!names.iter().any(|n| n.ends_with(".partial")), "{names:?}");
    assert!(support::read_log(&out.join("log.csv")).rows.len() > 50);
    assert_eq!(timing(&out)["complete"], false);
    assert!(run_files(&prefix).is_empty(), "{:?}", run_files(&prefix));
    // The session is gone: a second stop is a usage error, answered at once.
    let again = asv(&["stop", "--run", &prefix]);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("no running session"));
    let bad = asv(&["stop", "--run", "../etc"]);
    assert_eq!(bad.status.code(), Some(2));
}

/// SIGKILLs a run's supervisor and its loop processes at once, so nobody cleans up; waits
/// until they are gone.
fn kill_whole(run: &mut Running) {
    // The supervisor first, so that it cannot restart a child it sees die.
    kill(run.sup, libc::SIGKILL);
    for (pid, _) in &run.kids {
        kill(*pid, libc::SIGKILL);
    }
    let _ = run.guard.0.take().expect("the supervisor").wait();
    for (pid, cmd) in &run.kids {
        assert_gone(*pid, cmd);
    }
}

/// A run killed whole (supervisor and children at once) leaves its shared memory; the next
/// `asv status` removes it, and `asv clean` does the same, naming the run, while the files
/// of a live run beside them are never touched.
#[test]
fn the_shared_memory_of_a_run_killed_whole_is_removed_by_status_and_clean() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut a = Running::start(&run_args(&dir.path().join("a"), &["--duration", "60"]));
    let mut b = Running::start(&run_args(&dir.path().join("b"), &["--duration", "60"]));
    let live = Running::start(&run_args(&dir.path().join("live"), &["--duration", "60"]));
    kill_whole(&mut a);
    assert!(!run_files(&a.prefix).is_empty(), "the kill left the files");
    // Dead runs are taken for dead once their files are a little older than 2 s: each
    // command sweeps, so ask until it has (bounded).
    let swept = |cmd: &str, prefix: &str| {
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let o = asv(&[cmd]);
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            if run_files(prefix).is_empty() {
                return String::from_utf8_lossy(&o.stdout).into_owned();
            }
            assert!(Instant::now() < deadline, "{cmd} never removed {prefix}");
            std::thread::sleep(Duration::from_millis(500));
        }
    };
    swept("status", &a.prefix);
    assert!(
        !run_files(&live.prefix).is_empty(),
        "a live run is untouched"
    );
    kill_whole(&mut b);
    let said = swept("clean", &b.prefix);
    // Any asv run, status or clean sweeps too (another test's, or another clone's suite
    // beside this one, sharing the user's runs): the run is gone either way, and what clean
    // says names each run it removed and counts them.
    let removed = said
        .lines()
        .filter(|l| l.starts_with("removed asv_"))
        .count();
    assert!(
        said.ends_with(&format!("{removed} dead runs removed\n")),
        "{said}"
    );
    assert!(
        !run_files(&live.prefix).is_empty(),
        "a live run is untouched"
    );
    assert!(
        support::alive(live.sup),
        "the live run goes on after the sweeps"
    );
    kill(live.sup, libc::SIGINT);
    let live_prefix = live.prefix.clone();
    let o = live.finish();
    assert_eq!(
        o.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(run_files(&live_prefix).is_empty());
}

/// `asv swap` stopped by Ctrl-C while it waits for the run's answer exits 130, as shells
/// expect, and the run goes on.
#[test]
fn asv_swap_interrupted_while_it_waits_exits_130() {
    use std::process::Stdio;
    let dir = tempfile::tempdir().expect("temp dir");
    let pid_file = dir.path().join("sleep.pid");
    let bad = never_ready(dir.path(), &pid_file);
    let run = Running::start(&run_args(&dir.path().join("run"), &["--duration", "20"]));
    let swap = support::asv_command()
        .args(["swap", "--run", &run.prefix, "--bin"])
        .arg(&bad)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("asv swap starts");
    let _strays = Strays(vec![swap.id()]);
    pid_in(&pid_file); // the candidate runs: the swap is waiting for its answer
    let signalled = Instant::now();
    kill(swap.id(), libc::SIGINT);
    let o = swap.wait_with_output().expect("asv swap ends");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted"), "{err}");
    assert!(
        signalled.elapsed() < Duration::from_secs(5),
        "stopped at once"
    );
    assert!(alive(run.sup), "the run goes on");
    kill(run.sup, libc::SIGINT);
    let o = run.finish();
    assert_eq!(
        o.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// SIGINT at any moment of a run — while the processes start, at tick 0, mid-run — is exit
/// 130 every time, never 1: the run either left no folder (before tick 0) or a complete
/// partial one (no `.partial` file), and nothing in shared memory.
#[test]
fn sigint_at_any_moment_is_exit_130() {
    let dir = tempfile::tempdir().expect("temp dir");
    for (i, delay_ms) in [0u64, 20, 60, 120, 250, 500, 900, 1500]
        .into_iter()
        .enumerate()
    {
        let out = dir.path().join(format!("run-{i}"));
        let mut cmd = asv_run(&run_args(&out, &["--duration", "20"]));
        let child = cmd.spawn().expect("asv run starts");
        let sup = child.id();
        let guard = support::KillOnDrop(Some(child), Vec::new());
        std::thread::sleep(Duration::from_millis(delay_ms));
        kill(sup, libc::SIGINT);
        let mut guard = guard;
        let o = guard
            .0
            .take()
            .expect("the supervisor")
            .wait_with_output()
            .expect("asv run ends");
        let err = String::from_utf8_lossy(&o.stderr);
        // Before asv has its handlers (its first milliseconds), SIGINT's default action ends
        // it: the shell's $? is 130 for that too.
        use std::os::unix::process::ExitStatusExt;
        let shell_status = o.status.code().or(o.status.signal().map(|s| 128 + s));
        assert_eq!(shell_status, Some(130), "SIGINT after {delay_ms} ms: {err}");
        if out.exists() {
            let names: Vec<String> = std::fs::read_dir(&out)
                .expect("the run folder")
                .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
                .collect();
            assert!(
                !names.iter().any(|n| n.ends_with(".partial")),
                "after {delay_ms} ms: {names:?}"
            );
            assert!(
                names.iter().any(|n| n == "log.csv"),
                "after {delay_ms} ms: {names:?}"
            );
        }
    }
}
