//! Hot-swap and fault handling with real processes (SPEC §6): scheduled swaps are
//! reproduced byte for byte by `asv simulate`; a swap requested with `asv swap` keeps every
//! tick without a command jump; a controller that crashes, hangs, emits NaN or is killed is
//! replaced and the run completes; a killed reference is restarted; a killed plant ends the
//! run with the partial log; a killed supervisor takes its children with it. Nothing is left
//! running or in shared memory.

mod support;

use std::path::Path;
use std::time::{Duration, Instant};

use support::{
    alive, asv_run, child_pid, kill, largest_jump, read_log, rmse, run_files, run_to_end, timing,
    wait_for_controller, Running,
};

fn out_arg(dir: &Path) -> &str {
    dir.to_str().expect("utf-8 temp path")
}

fn assert_same_file(a: &Path, b: &Path) {
    let x = std::fs::read(a).unwrap_or_else(|e| panic!("{}: {e}", a.display()));
    let y = std::fs::read(b).unwrap_or_else(|e| panic!("{}: {e}", b.display()));
    assert!(x == y, "{} and {} differ", a.display(), b.display());
}

#[test]
fn scheduled_swaps_in_lockstep_equal_the_simulation() {
    let swaps = ["--swap-at", "30=fuzzy-pid", "--swap-at", "60=pid"];
    let sim = tempfile::tempdir().expect("temp dir");
    let mut args = vec![
        "simulate",
        "config/lemniscate.toml",
        "-q",
        "--out",
        out_arg(sim.path()),
    ];
    args.extend(swaps);
    let o = support::asv(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut run_args = vec!["config/lemniscate.toml", "--lockstep"];
    run_args.extend(swaps);
    let out = run_to_end(&run_args);
    assert_same_file(&sim.path().join("log.csv"), &out.path().join("log.csv"));
    assert_same_file(
        &sim.path().join("metrics.json"),
        &out.path().join("metrics.json"),
    );
    let t = timing(out.path());
    let s = t["swaps"].as_array().expect("swaps");
    assert_eq!(s.len(), 2, "{t}");
    assert_eq!(
        (
            s[0]["tick"].as_u64(),
            s[0]["from"].as_str(),
            s[0]["to"].as_str()
        ),
        (Some(3000), Some("pid#1"), Some("fuzzy-pid#2"))
    );
    assert_eq!(
        (s[1]["tick"].as_u64(), s[1]["to"].as_str()),
        (Some(6000), Some("pid#3"))
    );
    let log = read_log(&out.path().join("log.csv"));
    for (k, r) in log.rows.iter().enumerate() {
        let want = match k {
            0..=2999 => "pid#1",
            3000..=5999 => "fuzzy-pid#2",
            _ => "pid#3",
        };
        assert_eq!(r.controller, want, "tick {k}");
    }
    // Bumpless: at each swap tick the new controller commands exactly what the old one
    // would have (the run without that swap), so the jump there is the old law's own change.
    let plain = tempfile::tempdir().expect("temp dir");
    for (sw, prior) in s.iter().zip([vec![], vec!["--swap-at", "30=fuzzy-pid"]]) {
        let mut args = vec![
            "simulate",
            "config/lemniscate.toml",
            "-q",
            "--force", // the second run replaces the first's files
            "--out",
            out_arg(plain.path()),
        ];
        args.extend(prior);
        assert!(support::asv(&args).status.success());
        let without = read_log(&plain.path().join("log.csv"));
        let k = sw["tick"].as_u64().expect("tick") as usize;
        for c in ["tau_x", "tau_y", "tau_psi"] {
            let (got, want) = (log.rows[k].get(c), without.rows[k].get(c));
            assert!(
                (got - want).abs() < 1e-9,
                "{c} at swap tick {k}: {got} vs {want}"
            );
        }
        let jump = sw["command_jump"].as_f64().expect("jump");
        assert!((jump - largest_jump(&log, k, k + 1)).abs() < 1e-12);
    }
    assert_eq!(t["lost_samples"], 0);
}

#[test]
fn asv_swap_during_a_realtime_run_keeps_every_tick() {
    let out = tempfile::tempdir().expect("temp dir");
    let run = Running::start(&[
        "config/circular.toml",
        "--duration",
        "6",
        "--out",
        out_arg(out.path()),
    ]);
    let prefix = run.prefix.clone();
    std::thread::sleep(Duration::from_millis(1000));
    let o = support::asv(&["swap", "fuzzy-pid", "--run", &prefix]);
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{said} {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(said.contains("fuzzy-pid#2 active from tick"), "{said}");
    let o = run.finish();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t = timing(out.path());
    assert_eq!(t["ticks"], 600);
    assert_eq!(t["lost_samples"], 0);
    let swaps = t["swaps"].as_array().expect("swaps");
    assert_eq!(swaps.len(), 1, "{t}");
    let k = swaps[0]["tick"].as_u64().expect("tick") as usize;
    let log = read_log(&out.path().join("log.csv"));
    assert!(log.rows[..k].iter().all(|r| r.controller == "pid#1"));
    assert!(log.rows[k..].iter().all(|r| r.controller == "fuzzy-pid#2"));
    // The swap tick continues the old command trajectory: its change is of the size of the
    // ticks before (a bump from an unprepared controller would be orders of magnitude larger).
    let jump = swaps[0]["command_jump"].as_f64().expect("jump");
    assert!(
        jump <= 2.0 * largest_jump(&log, k - 100, k) + 1e-9,
        "jump {jump} at tick {k}"
    );
    assert!(run_files(&prefix).is_empty());
}

/// Runs with an injected controller fault; the run must complete with a restart.
fn fault_run(fault: &str, lockstep: bool) -> (tempfile::TempDir, serde_json::Value) {
    let mut args = vec![
        "config/circular.toml",
        "--duration",
        // Long enough that a restart on a busy host (seconds, in a debug build beside a
        // compiler) still leaves the new instance commanding at the end.
        "20",
    ];
    if lockstep {
        args.push("--lockstep");
    }
    let out = support::run_to_end_with(&args, Some(fault));
    let t = timing(out.path());
    assert_eq!(t["ticks"], 2000, "{fault}: {t}");
    assert_eq!(t["lost_samples"], 0, "{fault}: {t}");
    let restarts = t["restarts"].as_array().expect("restarts");
    assert!(!restarts.is_empty(), "{fault}: {t}");
    assert_eq!(restarts[0]["process"], "controller");
    let log = read_log(&out.path().join("log.csv"));
    assert_eq!(log.rows.len(), 2000);
    // read_log refuses a non-finite field, naming it: NaN reaching the log fails above.
    let last = &log.rows.last().expect("rows").controller;
    assert!(
        last.ends_with("#2"),
        "{fault}: the restarted controller commands at the end, not {last}: {t}"
    );
    (out, t)
}

#[test]
fn crashing_controller_is_replaced() {
    for lockstep in [false, true] {
        let (_out, t) = fault_run("crash-at=150", lockstep);
        assert!(
            t["restarts"][0]["reason"]
                .as_str()
                .expect("reason")
                .contains("signal"),
            "{t}"
        );
        // Realtime: the failsafe held the vessel from the first missed tick until the new
        // instance commanded (how many ticks that takes is measured, not asserted).
        if !lockstep {
            assert!(t["deadline_misses"].as_u64().expect("count") >= 1, "{t}");
        }
    }
}

#[test]
fn hanging_controller_is_killed_and_replaced() {
    for lockstep in [false, true] {
        let (_out, t) = fault_run("hang-at=150", lockstep);
        assert!(
            t["restarts"][0]["reason"]
                .as_str()
                .expect("reason")
                .contains("hung"),
            "{t}"
        );
    }
}

#[test]
fn nan_commands_are_rejected_and_the_controller_replaced() {
    for lockstep in [false, true] {
        let (_out, t) = fault_run("nan-at=150", lockstep);
        assert!(t["rejected_commands"].as_u64().expect("count") >= 1, "{t}");
        assert!(
            t["restarts"][0]["reason"]
                .as_str()
                .expect("reason")
                .contains("rejected"),
            "{t}"
        );
    }
}

/// Starts a realtime run of `secs`, waits until it ticks, SIGKILLs the child matching
/// `victim` after `after`, and waits for the supervisor. Returns its exit code, stderr,
/// output folder and prefix.
fn kill_during_run(
    victim: &str,
    secs: &str,
    after: Duration,
) -> (Option<i32>, String, tempfile::TempDir, String) {
    let out = tempfile::tempdir().expect("temp dir");
    let run = Running::start(&[
        "config/circular.toml",
        "--duration",
        secs,
        "--out",
        out_arg(out.path()),
    ]);
    let (sup, prefix, kids) = (run.sup, run.prefix.clone(), run.kids.clone());
    std::thread::sleep(after);
    let pid = child_pid(sup, victim).unwrap_or_else(|| panic!("no {victim} child"));
    kill(pid, libc::SIGKILL);
    let o = run.finish();
    for (pid, cmd) in &kids {
        assert!(!alive(*pid), "{pid} ({cmd}) survived");
    }
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).to_string(),
        out,
        prefix,
    )
}

#[test]
fn sigkilled_controller_is_restarted_bumplessly() {
    let (code, stderr, out, prefix) =
        kill_during_run("asv-controller", "15", Duration::from_millis(1500));
    assert_eq!(code, Some(0), "{stderr}");
    let t = timing(out.path());
    assert_eq!(t["ticks"], 1500);
    assert_eq!(t["lost_samples"], 0);
    assert_eq!(t["restarts"].as_array().expect("restarts").len(), 1, "{t}");
    let log = read_log(&out.path().join("log.csv"));
    let k = log
        .rows
        .iter()
        .position(|r| r.controller == "pid#2")
        .expect("the new instance commands");
    let jump = ["tau_x", "tau_y", "tau_psi"]
        .iter()
        .map(|c| (log.rows[k].get(c) - log.rows[k - 1].get(c)).abs())
        .fold(0.0, f64::max);
    assert!(
        jump <= largest_jump(&log, k - 100, k) + 1e-9,
        "restart jump {jump} at {k}"
    );
    assert!(run_files(&prefix).is_empty());
}

#[test]
fn sigkilled_reference_is_restarted() {
    let (code, stderr, out, prefix) =
        kill_during_run("asv-reference", "5", Duration::from_millis(1000));
    assert_eq!(code, Some(0), "{stderr}");
    let t = timing(out.path());
    assert_eq!(t["ticks"], 500);
    let r = t["restarts"].as_array().expect("restarts");
    assert!(r.iter().any(|x| x["process"] == "reference"), "{t}");
    assert!(run_files(&prefix).is_empty());
}

#[test]
fn sigkilled_plant_ends_the_run_with_the_partial_log() {
    let started = Instant::now();
    let (code, stderr, out, prefix) =
        kill_during_run("asv-plant", "30", Duration::from_millis(1000));
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("plant"), "{stderr}");
    assert!(started.elapsed() < Duration::from_secs(15));
    let log = read_log(&out.path().join("log.csv"));
    assert!(
        !log.rows.is_empty() && log.rows.len() < 3000,
        "{} rows",
        log.rows.len()
    );
    assert!(log.rows.iter().enumerate().all(|(k, r)| r.tick == k as u64));
    assert!(run_files(&prefix).is_empty(), "{:?}", run_files(&prefix));
}

#[test]
fn sigkilled_supervisor_takes_its_children_along() {
    let out = tempfile::tempdir().expect("temp dir");
    let run = Running::start(&[
        "config/circular.toml",
        "--duration",
        "30",
        "--out",
        out_arg(out.path()),
    ]);
    let (sup, prefix, kids) = (run.sup, run.prefix.clone(), run.kids.clone());
    std::thread::sleep(Duration::from_millis(800));
    kill(sup, libc::SIGKILL);
    let mut run = run;
    let _ = run.guard.0.take().expect("child").wait();
    let deadline = Instant::now() + Duration::from_secs(5);
    while kids.iter().any(|(p, _)| alive(*p)) {
        assert!(Instant::now() < deadline, "orphans: {kids:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
    // The orphaned plant removes the run's files once its peers are gone.
    let deadline = Instant::now() + Duration::from_secs(5);
    while !run_files(&prefix).is_empty() {
        assert!(
            Instant::now() < deadline,
            "left behind: {:?}",
            run_files(&prefix)
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A copy of `config/circular.toml` in `dir` allowing 20 restarts a minute (ten SIGKILLs
/// within a minute are more than the default allows), with `replace` applied.
fn many_restarts(dir: &Path, replace: &[(&str, &str)]) -> std::path::PathBuf {
    let mut edits = vec![("max_restarts = 5", "max_restarts = 20")];
    edits.extend_from_slice(replace);
    scenario_with(dir, "many-restarts.toml", &edits)
}

/// Ten SIGKILLs of the controller at random ticks of one realtime run: ten restarts, each
/// bumpless: the first command the plant applies from the new instance is the one it held, so
/// the jump never exceeds the largest per-tick change of the 100 ticks before it.
#[test]
fn ten_sigkilled_controllers_are_each_restarted_bumplessly() {
    let dir = tempfile::tempdir().expect("temp dir");
    let scenario = many_restarts(dir.path(), &[]);
    let out = dir.path().join("out");
    let run = Running::start(&[
        scenario.to_str().expect("utf-8"),
        "--duration",
        "60",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    support::restarts::ten_sigkills(run, &out, "asv-controller", "pid");
}

/// The scenario's `[external.feedback-linearization]` with integral action on every axis:
/// state that a restart must carry.
const FL_WITH_KI: (&str, &str) = (
    "ki = [0.0, 0.0, 0.0]   # the model cancels",
    "ki = [0.5, 0.5, 0.5]   # integral action on: state a restart carries; the model cancels",
);

/// The same with a user's law with integral action (`asv-fl-controller`, `ki > 0`): each of
/// the ten restarts continues the failed instance's integral (the law's own hand-over block,
/// which the plant's applied samples carry) and starts at the held command.
#[test]
fn ten_sigkilled_fl_controllers_with_integral_action_are_each_restarted_bumplessly() {
    let dir = tempfile::tempdir().expect("temp dir");
    let scenario = many_restarts(dir.path(), &[FL_WITH_KI]);
    let out = dir.path().join("out");
    let fl = fl_controller();
    let run = Running::start(&[
        scenario.to_str().expect("utf-8"),
        "--duration",
        "60",
        "--controller-bin",
        &fl,
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    support::restarts::ten_sigkills(run, &out, "asv-fl-controller", "feedback-linearization");
}

/// [`support::restarts::crash_at_150_twice`] with the test build's injected crash
/// (`crash-at=150`) of the first controller of `asv run ARGS`.
fn crash_at_150_twice(args: &[&str], ticks: usize, restarted: &str) {
    let run = || support::run_to_end_with(args, Some("crash-at=150"));
    support::restarts::crash_at_150_twice(run, ticks, restarted);
}

/// A crash injected at a fixed tick in lockstep: the run is deterministic (two runs, the
/// same bytes), and the restarted instance's first command is the held one, to the bit.
#[test]
fn lockstep_crash_restart_is_deterministic_and_resumes_from_the_held_command() {
    crash_at_150_twice(&["config/circular.toml", "--lockstep"], 10_000, "pid#2");
}

/// The same with a user's law with integral action (`asv-fl-controller`, `ki > 0`), whose
/// restart continues the failed instance's integral from its own hand-over block.
#[test]
fn a_lockstep_crash_of_a_law_with_integral_action_restarts_the_same_way_twice() {
    let dir = tempfile::tempdir().expect("temp dir");
    let scenario = scenario_with(dir.path(), "fl-ki.toml", &[FL_WITH_KI]);
    let fl = fl_controller();
    let s = scenario.to_str().expect("utf-8");
    let args = [s, "--lockstep", "--duration", "20", "--controller-bin", &fl];
    crash_at_150_twice(&args, 2000, "feedback-linearization#2");
}

/// A crash before a scheduled swap: the restart (epoch 3) takes over at the crash tick, the
/// swap still happens at its tick with its own standby (epoch 2), and the run completes the
/// same way every time. (The standby used to take the restart for its supersession and
/// exit, and the plant then waited at the swap tick for a controller that was gone.)
#[test]
fn a_crash_before_a_scheduled_swap_leaves_the_swap_in_place() {
    let args = [
        "config/circular.toml",
        "--lockstep",
        "--duration",
        "10",
        "--swap-at",
        "6=fuzzy-pid",
    ];
    let crash = Some("crash-at=200");
    let a = support::run_to_end_with(&args, crash);
    let b = support::run_to_end_with(&args, crash);
    assert_same_file(&a.path().join("log.csv"), &b.path().join("log.csv"));
    let log = read_log(&a.path().join("log.csv"));
    assert_eq!(log.rows.len(), 1000);
    for (k, r) in log.rows.iter().enumerate() {
        let want = match k {
            0..200 => "pid#1",
            200..600 => "pid#3",
            _ => "fuzzy-pid#2",
        };
        assert_eq!(r.controller, want, "tick {k}");
    }
    let t = timing(a.path());
    assert_eq!(t["restarts"].as_array().expect("restarts").len(), 1, "{t}");
    assert_eq!(t["lost_samples"], 0);
    let s = t["swaps"].as_array().expect("swaps");
    assert!(
        s.iter()
            .any(|s| s["tick"] == 600 && s["to"] == "fuzzy-pid#2"),
        "{t}"
    );
}

/// A scheduled swap's standby killed before its tick is replaced by a new standby for the
/// same tick: the swap still happens there, from the replacement, and counts as a restart.
#[test]
fn a_killed_standby_is_replaced_and_the_swap_happens_at_its_tick() {
    let out = tempfile::tempdir().expect("temp dir");
    let run = Running::start(&[
        "config/circular.toml",
        "--duration",
        "6",
        "--swap-at",
        "4=fuzzy-pid",
        "--out",
        out_arg(out.path()),
    ]);
    std::thread::sleep(Duration::from_millis(1000));
    let standby = support::restarts::controller_process(run.sup, "asv-controller", 2)
        .expect("the standby of the swap");
    kill(standby, libc::SIGKILL);
    let o = run.finish();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{stderr}");
    let t = timing(out.path());
    assert_eq!(t["ticks"], 600);
    assert_eq!(t["lost_samples"], 0);
    let restarts = t["restarts"].as_array().expect("restarts");
    assert_eq!(restarts.len(), 1, "{t}");
    assert!(
        restarts[0]["reason"]
            .as_str()
            .is_some_and(|r| r.starts_with("standby 2 for tick 400:")),
        "{t}"
    );
    let log = read_log(&out.path().join("log.csv"));
    assert_eq!(log.rows.len(), 600);
    // A tick whose command was late (a loaded host) holds the last one applied and keeps
    // its label: judge the ticks the plant applied a command at.
    let ticks = support::read_timing(&out.path().join("timing.csv"));
    let applied = |k: usize| ticks[k].verdict == asv_run_folder::record::Verdict::Applied;
    for (k, r) in log.rows.iter().enumerate().filter(|(k, _)| applied(*k)) {
        let want = if k < 400 { "pid#1" } else { "fuzzy-pid#3" };
        assert_eq!(r.controller, want, "tick {k}");
    }
    let after = (400..600).filter(|k| applied(*k)).count();
    assert!(
        after >= 150,
        "only {after} of the 200 ticks after the swap applied"
    );
}

/// A plant stopped for half a second (SIGSTOP, then SIGCONT) resynchronises to its schedule:
/// the ticks it missed are skipped in one block, recorded as such, the supervisor warns, and
/// the controller, which was never asked for those ticks, is not blamed.
#[test]
fn stopped_plant_resynchronises_instead_of_replaying_its_ticks() {
    let out = tempfile::tempdir().expect("temp dir");
    let run = Running::start(&[
        "config/circular.toml",
        "--duration",
        "5",
        "--out",
        out_arg(out.path()),
    ]);
    let sup = run.sup;
    std::thread::sleep(Duration::from_millis(1000));
    let plant = child_pid(sup, "asv-plant").expect("plant");
    kill(plant, libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(600));
    kill(plant, libc::SIGCONT);
    let o = run.finish();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(stderr.contains("fell behind its schedule"), "{stderr}");
    let t = timing(out.path());
    assert_eq!(t["ticks"], 500, "{t}");
    assert_eq!(t["lost_samples"], 0, "{t}");
    assert_eq!(t["restarts"].as_array().expect("restarts").len(), 0, "{t}");
    // One block of about 60 ticks (the stop), plus whatever a busy host adds elsewhere.
    let ranges = t["skipped_ranges"].as_array().expect("ranges");
    let longest = ranges
        .iter()
        .map(|r| r[1].as_u64().expect("last") - r[0].as_u64().expect("first") + 1)
        .max()
        .expect("a skipped range");
    assert!(longest >= 50, "{t}");
    let log = read_log(&out.path().join("log.csv"));
    assert_eq!(log.rows.len(), 500);
    assert!(log.rows.iter().enumerate().all(|(k, r)| r.tick == k as u64));
    // The replay models the skipped ticks (no controller answered them): it is the run, to
    // the bit, on every tick but those the plant held past their deadline (it differed on
    // every tick from the stop on). A controller held up elsewhere may have skipped a state,
    // which the log cannot tell: then only the ticks up to that miss are compared.
    let again = tempfile::tempdir().expect("temp dir");
    let replayed = again.path().join("replay");
    let o = support::asv(&[
        "replay",
        out_arg(out.path()),
        "-q",
        "--out",
        out_arg(&replayed),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ticks = support::read_timing(&out.path().join("timing.csv"));
    use asv_run_folder::record::Verdict;
    let skipped: Vec<u64> = ticks
        .iter()
        .filter(|t| t.verdict == Verdict::Skipped)
        .map(|t| t.tick)
        .collect();
    let (first, last) = (skipped[0], *skipped.last().expect("skipped ticks"));
    let held = |t: &&asv_run_folder::record::TickTiming| {
        matches!(t.verdict, Verdict::DeadlineMiss | Verdict::Rejected)
    };
    // Misses at the start or around the stop are the plant's; another is the controller's.
    let upto = ticks
        .iter()
        .filter(held)
        .find(|t| t.tick > 2 && !(first.saturating_sub(2)..=last + 2).contains(&t.tick))
        .map_or(ticks.len(), |t| t.tick as usize);
    let csv = std::fs::read_to_string(replayed.join("replay.csv")).expect("replay.csv");
    for (row, tick) in csv.lines().skip(1).zip(&ticks).take(upto) {
        let d: Vec<f64> = row
            .split(',')
            .skip(10)
            .map(|v| v.parse().expect("a number"))
            .collect();
        assert!(
            d.iter().all(|d| *d == 0.0) || held(&tick),
            "tick {}: {row}",
            tick.tick
        );
    }
    if upto <= last as usize {
        eprintln!("a deadline miss at tick {upto}, before the stop ended: checked up to it");
    }
}

/// In lockstep a plant that stops ticking leaves its controller waiting, not hung: the
/// controller's heartbeats keep the supervisor from restarting it.
#[test]
fn a_stalled_lockstep_plant_does_not_get_its_controller_restarted() {
    let out = tempfile::tempdir().expect("temp dir");
    let run = Running::start(&[
        "config/circular.toml",
        "--lockstep",
        "--duration",
        "3000",
        "--out",
        out_arg(out.path()),
    ]);
    let sup = run.sup;
    let plant = child_pid(sup, "asv-plant").expect("plant");
    kill(plant, libc::SIGSTOP);
    // Three times the hang timeout.
    std::thread::sleep(Duration::from_millis(3000));
    kill(plant, libc::SIGCONT);
    std::thread::sleep(Duration::from_millis(300));
    kill(sup, libc::SIGINT);
    let o = run.finish();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("interrupted"), "{stderr}");
    let t = timing(out.path());
    assert_eq!(t["restarts"].as_array().expect("restarts").len(), 0, "{t}");
    assert_eq!(t["skipped_ticks"], 0, "lockstep skips nothing: {t}");
    assert!(t["ticks"].as_u64().expect("ticks") > 0, "{t}");
}

/// `config/circular.toml` with `[realtime]` keys replaced, written into `dir`.
fn scenario_with(dir: &Path, name: &str, replace: &[(&str, &str)]) -> std::path::PathBuf {
    let mut text =
        std::fs::read_to_string(support::repo_file("config/circular.toml")).expect("circular");
    for (from, to) in replace {
        assert!(text.contains(from), "{from} in circular.toml");
        text = text.replace(from, to);
    }
    let path = dir.join(name);
    std::fs::write(&path, text).expect("scenario written");
    path
}

/// At a scheduled swap in lockstep the plant waits for the standby's first command; the
/// superseded instance has exited 0 meanwhile and its command is still the last applied.
/// Such a pause (forced here: the standby stalls 1.5 s before its first command) is not a
/// controller that quit: no restart, and the log is `asv simulate`'s. (On a busy host it was
/// taken for one: the old law was restarted and superseded the swapped-in one.)
#[test]
fn a_pause_at_a_scheduled_swap_is_not_a_controller_that_quit() {
    let dir = tempfile::tempdir().expect("temp dir");
    let scenario = scenario_with(
        dir.path(),
        "patient.toml",
        &[("hang_timeout = 1.0", "hang_timeout = 10.0")],
    );
    let scenario = scenario.to_str().expect("utf-8");
    let sim = dir.path().join("sim");
    let swap = ["--swap-at", "3=fuzzy-pid", "--duration", "6"];
    let args = ["simulate", scenario, "-q", "--out", out_arg(&sim)];
    let o = support::asv(&[&args[..], &swap[..]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let run = support::run_to_end_with(
        &[&[scenario, "--lockstep"][..], &swap[..]].concat(),
        Some("2:stall-at=300"),
    );
    let t = timing(run.path());
    assert_eq!(t["restarts"].as_array().map(Vec::len), Some(0), "{t}");
    assert_same_file(&sim.join("log.csv"), &run.path().join("log.csv"));
}

/// With `max_restarts = 0` the first failure ends the run, saying which limit it hit.
#[test]
fn restart_limit_zero_ends_the_run_at_the_first_failure() {
    let dir = tempfile::tempdir().expect("temp dir");
    let scenario = scenario_with(
        dir.path(),
        "no-restarts.toml",
        &[("max_restarts = 5", "max_restarts = 0")],
    );
    let out = dir.path().join("out");
    let mut cmd = asv_run(&[
        scenario.to_str().expect("utf-8"),
        "--lockstep",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    let o = support::inject(&mut cmd, "crash-at=150")
        .output()
        .expect("asv run starts");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("realtime.max_restarts"), "{stderr}");
    let log = read_log(&out.join("log.csv"));
    assert_eq!(log.rows.len(), 150, "the partial log ends at the crash");
}

/// The limit is a rate: with at most one restart per second, three kills two seconds apart
/// are all restarted (a lifetime count of one would have ended the run at the second), and
/// each replacement is started with the settings of the instance it replaces.
#[test]
fn restart_limit_is_a_rate_and_restarts_keep_the_instance_settings() {
    let dir = tempfile::tempdir().expect("temp dir");
    let scenario = scenario_with(
        dir.path(),
        "rate.toml",
        &[
            ("max_restarts = 5", "max_restarts = 1"),
            ("restart_window = 60.0", "restart_window = 1.0"),
        ],
    );
    // The swapped-in controller takes its gains from another file with the same tick.
    let other = scenario_with(
        dir.path(),
        "other-gains.toml",
        &[("kp = [100.0, 100.0, 1.0]", "kp = [90.0, 90.0, 2.0]")],
    );
    let other_dt = scenario_with(dir.path(), "other-dt.toml", &[("dt = 0.01", "dt = 0.02")]);
    let out = dir.path().join("out");
    let run = Running::start(&[
        scenario.to_str().expect("utf-8"),
        "--duration",
        "60",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    let (sup, prefix) = (run.sup, run.prefix.clone());
    // A different tick is refused up front, and nothing is started.
    let o = support::asv(&[
        "swap",
        "pid",
        "--run",
        &prefix,
        "--scenario",
        other_dt.to_str().expect("utf-8"),
    ]);
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(!o.status.success(), "{said}");
    assert!(said.contains("simulation.dt"), "{said}");
    assert!(
        support::restarts::controller_process(sup, "asv-controller", 2).is_none(),
        "nothing was started"
    );
    let o = support::asv(&[
        "swap",
        "pid",
        "--run",
        &prefix,
        "--scenario",
        other.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let other_arg = other.to_str().expect("utf-8").to_string();
    for n in 2..=4u32 {
        assert!(
            wait_for_controller(&prefix, &format!("pid#{n}"), Duration::from_secs(30)),
            "pid#{n} never became active"
        );
        let (pid, cmd) = support::children_of(sup)
            .into_iter()
            .find(|(_, c)| c.contains("asv-controller") && c.contains(&format!("--epoch {n} ")))
            .unwrap_or_else(|| panic!("no pid#{n} process"));
        assert!(cmd.contains(&other_arg), "pid#{n} keeps --scenario: {cmd}");
        std::thread::sleep(Duration::from_millis(2000));
        kill(pid, libc::SIGKILL);
    }
    assert!(
        wait_for_controller(&prefix, "pid#5", Duration::from_secs(30)),
        "pid#5 never became active"
    );
    kill(sup, libc::SIGINT);
    let o = run.finish();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("interrupted"), "{stderr}");
    let t = timing(&out);
    assert_eq!(t["restarts"].as_array().expect("restarts").len(), 3, "{t}");
    assert!(run_files(&prefix).is_empty());
}

/// The external controller of `examples/fl-controller`, as a user would build and start it.
fn fl_controller() -> String {
    let bin = support::process_binaries().join("asv-fl-controller");
    bin.to_str().expect("utf-8 path").to_string()
}

/// `asv run --controller-bin` starts the run with a user's controller: lockstep is
/// deterministic with it (two runs, the same bytes), the log names it, and it is a real
/// controller — on both shipped scenarios it tracks better than the paper's PID.
#[test]
fn an_external_controller_runs_lockstep_deterministically_and_beats_the_pid() {
    let fl = fl_controller();
    for scenario in ["config/circular.toml", "config/lemniscate.toml"] {
        let args = [scenario, "--lockstep", "--controller-bin", &fl];
        let a = run_to_end(&args);
        let b = run_to_end(&args);
        assert_same_file(&a.path().join("log.csv"), &b.path().join("log.csv"));
        let log = read_log(&a.path().join("log.csv"));
        assert_eq!(log.rows.len(), 10_000);
        assert!(log
            .rows
            .iter()
            .all(|r| r.controller == "feedback-linearization#1"));
        let pid = tempfile::tempdir().expect("temp dir");
        let o = support::asv(&[
            "simulate",
            scenario,
            "--controller",
            "pid",
            "-q",
            "--out",
            out_arg(pid.path()),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let ((fl_pos, fl_psi), (pid_pos, pid_psi)) = (rmse(a.path()), rmse(pid.path()));
        assert!(
            fl_pos < pid_pos,
            "{scenario}: position {fl_pos} vs PID {pid_pos}"
        );
        assert!(
            fl_psi < pid_psi,
            "{scenario}: heading {fl_psi} vs PID {pid_psi}"
        );
    }
}

/// `asv swap --bin` to a user's controller during a realtime run, and `asv swap pid` back:
/// every tick is recorded, the log names the three instances in order at the swap ticks.
#[test]
fn asv_swap_to_an_external_controller_and_back_keeps_every_tick() {
    let fl = fl_controller();
    let out = tempfile::tempdir().expect("temp dir");
    let run = Running::start(&[
        "config/circular.toml",
        "--duration",
        "8",
        "--out",
        out_arg(out.path()),
    ]);
    let prefix = run.prefix.clone();
    std::thread::sleep(Duration::from_millis(1000));
    for (args, said) in [
        (
            vec!["swap", "--bin", fl.as_str(), "--run", &prefix],
            "feedback-linearization#2 active from tick",
        ),
        (
            vec!["swap", "pid", "--run", &prefix],
            "pid#3 active from tick",
        ),
    ] {
        let o = support::asv(&args);
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success() && text.contains(said),
            "{args:?}: {text} {}",
            String::from_utf8_lossy(&o.stderr)
        );
        std::thread::sleep(Duration::from_millis(500));
    }
    let o = run.finish();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t = timing(out.path());
    assert_eq!(
        (t["ticks"].as_u64(), t["lost_samples"].as_u64()),
        (Some(800), Some(0))
    );
    let swaps = t["swaps"].as_array().expect("swaps");
    let at: Vec<usize> = swaps
        .iter()
        .map(|s| s["tick"].as_u64().expect("tick") as usize)
        .collect();
    assert_eq!(at.len(), 2, "{t}");
    let log = read_log(&out.path().join("log.csv"));
    assert!(log.rows.iter().enumerate().all(|(k, r)| r.tick == k as u64));
    assert!(log.rows[..at[0]].iter().all(|r| r.controller == "pid#1"));
    assert!(log.rows[at[0]..at[1]]
        .iter()
        .all(|r| r.controller == "feedback-linearization#2"));
    assert!(log.rows[at[1]..].iter().all(|r| r.controller == "pid#3"));
    assert!(run_files(&prefix).is_empty());
}

/// A `--controller-bin` that cannot be started is bad input, refused before anything starts.
#[test]
fn a_controller_bin_that_is_not_executable_is_refused() {
    let o = support::asv(&[
        "run",
        "config/circular.toml",
        "--controller-bin",
        "config/circular.toml",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        String::from_utf8_lossy(&o.stderr),
        "error: --controller-bin config/circular.toml: not executable\n"
    );
}
