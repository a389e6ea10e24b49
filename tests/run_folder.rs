//! Run folders describe themselves: default names that sort and say what ran, `runs/latest`,
//! the scenario as it was read and `run.json` (build, command line, machine, scheduling, the
//! controller timeline), for every command that writes a folder.

mod support;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Output;

use asv_run_folder::run_json::RunInfo;
use support::{asv_command, repo, repo_file};

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `asv ARGS` from `cwd`.
fn asv_in(cwd: &Path, args: &[&str]) -> Output {
    asv_in_with(asv_command(), cwd, args)
}

/// [`asv_in`] with a command of the caller's (its environment, say).
fn asv_in_with(mut cmd: std::process::Command, cwd: &Path, args: &[&str]) -> Output {
    let o = cmd
        .args(args)
        .current_dir(cwd)
        .stdin(std::process::Stdio::null())
        .output()
        .expect("asv starts");
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    o
}

/// Whether `name` is `YYYY-MM-DDTHH-MM-SS_<rest>` with `rest` as given (a `-n` tie counter
/// allowed after it).
fn is_named(name: &str, rest: &str) -> bool {
    let (stamp, tail) = name.split_at(name.len().min(19));
    let digits_at = [0, 1, 2, 3, 5, 6, 8, 9, 11, 12, 14, 15, 17, 18];
    let stamp_ok = stamp.len() == 19
        && digits_at
            .iter()
            .all(|&i| stamp.as_bytes()[i].is_ascii_digit())
        && [4, 7, 13, 16].iter().all(|&i| stamp.as_bytes()[i] == b'-')
        && stamp.as_bytes()[10] == b'T';
    let Some(tail) = tail.strip_prefix('_') else {
        return false;
    };
    let counter_ok = match tail.strip_prefix(rest) {
        Some("") => true,
        Some(n) => n
            .strip_prefix('-')
            .is_some_and(|n| n.parse::<u32>().is_ok_and(|n| n >= 2)),
        None => false,
    };
    stamp_ok && counter_ok
}

fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(dir)
        .expect("listing")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn latest(runs: &Path) -> PathBuf {
    link(runs, "latest")
}

fn link(runs: &Path, name: &str) -> PathBuf {
    fs::read_link(runs.join(name)).unwrap_or_else(|e| panic!("runs/{name} is a link: {e}"))
}

#[test]
fn default_folders_sort_say_what_ran_and_latest_points_to_the_newest() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let scenario = repo_file("config/circular.toml");
    let scenario = scenario.to_str().expect("utf-8 path");
    let args = ["simulate", scenario, "--duration", "1", "-q"];
    let a = asv_in(tmp.path(), &args);
    let b = asv_in(
        tmp.path(),
        &[&args[..], &["--controller", "fuzzy-pid"]].concat(),
    );
    let runs = tmp.path().join("runs");
    let names: Vec<String> = entries(&runs)
        .into_iter()
        .filter(|n| n != "latest")
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
    let pid = names
        .iter()
        .find(|n| is_named(n, "circular_pid_simulate"))
        .expect("the pid run's folder");
    let fuzzy = names
        .iter()
        .find(|n| is_named(n, "circular_fuzzy-pid_simulate"))
        .expect("the fuzzy-pid run's folder");
    // -q prints the folder alone, for scripts.
    for (o, name) in [(&a, pid), (&b, fuzzy)] {
        assert_eq!(String::from_utf8_lossy(&o.stdout), format!("runs/{name}\n"));
    }
    assert_eq!(latest(&runs), Path::new(fuzzy));
    // The same command twice in a second: a counter breaks the tie, never a shared folder.
    let c = asv_in(tmp.path(), &args);
    let d = asv_in(tmp.path(), &args);
    let (c, d) = (
        String::from_utf8_lossy(&c.stdout).trim().to_string(),
        String::from_utf8_lossy(&d.stdout).trim().to_string(),
    );
    assert_ne!(c, d);
    for f in [&c, &d] {
        let name = f.strip_prefix("runs/").expect("under runs/");
        assert!(is_named(name, "circular_pid_simulate"), "{name}");
    }
    assert_eq!(
        latest(&runs),
        Path::new(d.strip_prefix("runs/").expect("runs/"))
    );
    // A `latest` the user made is theirs: left alone, and the run still succeeds.
    fs::remove_file(runs.join("latest")).expect("removing the link");
    fs::create_dir(runs.join("latest")).expect("a folder named latest");
    let o = asv_in(tmp.path(), &args);
    assert!(
        stderr(&o).contains("runs/latest: not updated"),
        "{}",
        stderr(&o)
    );
    assert!(entries(&runs.join("latest")).is_empty());
}

/// `(first tick, last tick, controller, cause)` of each entry of the controller timeline.
fn timeline(info: &RunInfo) -> Vec<(u64, u64, &str, &str)> {
    info.controller_timeline
        .iter()
        .map(|e| {
            (
                e.first_tick,
                e.last_tick,
                e.controller.as_str(),
                e.cause.as_str(),
            )
        })
        .collect()
}

fn git_head() -> Option<String> {
    let o = std::process::Command::new("git")
        .args(["rev-parse", "--verify", "HEAD"])
        .current_dir(repo())
        .output()
        .ok()?;
    o.status
        .success()
        .then(|| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

#[test]
fn run_json_says_what_produced_a_simulated_run() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("out");
    let out_s = out.to_str().expect("utf-8 path");
    let scenario = repo_file("config/circular.toml");
    let args = [
        "simulate",
        scenario.to_str().expect("utf-8 path"),
        "--duration",
        "3",
        "--swap-at",
        "1=fuzzy-pid",
        "-q",
        "--out",
        out_s,
    ];
    asv_in(tmp.path(), &args);
    assert_eq!(
        fs::read(out.join("scenario.toml")).expect("the copy"),
        fs::read(&scenario).expect("the scenario"),
        "the scenario is kept byte for byte"
    );
    let info = RunInfo::read(&out).expect("run.json reads back");
    assert_eq!(info.command, "simulate");
    assert_eq!(&info.command_line[1..], &args[..]);
    assert_eq!(info.asv_version, env!("CARGO_PKG_VERSION"));
    assert_eq!(info.git_commit, git_head());
    assert_eq!(info.folder, "out");
    assert_eq!(info.run_id, None);
    assert_eq!(info.mode.as_deref(), Some("simulate"));
    assert_eq!(info.controller.as_deref(), Some("pid"));
    let s = info.scenario.as_ref().expect("the scenario");
    assert_eq!(
        (s.name.as_str(), s.dt, s.duration_s),
        ("circular", 0.01, 3.0)
    );
    assert_eq!(s.copy, "scenario.toml");
    assert_eq!(
        s.scheduled_swaps
            .iter()
            .map(|w| (w.tick, w.controller.as_str()))
            .collect::<Vec<_>>(),
        [(100, "fuzzy-pid")]
    );
    let kernel = fs::read_to_string("/proc/sys/kernel/osrelease").expect("kernel release");
    assert_eq!(info.host.kernel, kernel.trim());
    assert!(
        info.host.cpus >= 1 && !info.host.name.is_empty(),
        "{:?}",
        info.host
    );
    assert!(
        info.scheduling.policy.starts_with("SCHED_"),
        "{:?}",
        info.scheduling
    );
    assert!(info.started_utc.ends_with('Z') && info.started_utc.len() == 20);
    assert_eq!(
        timeline(&info),
        [(0, 99, "pid#1", "start"), (100, 299, "fuzzy-pid#2", "swap")]
    );
    // --force replaces a described folder's files, run.json and scenario.toml included.
    let mut again = args.to_vec();
    again[3] = "2";
    again.push("--force");
    asv_in(tmp.path(), &again);
    let info = RunInfo::read(&out).expect("run.json reads back");
    assert_eq!(
        info.controller_timeline.last().map(|e| e.last_tick),
        Some(199)
    );
}

#[test]
fn run_json_of_a_multiprocess_run_has_its_session_and_its_restart() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("out");
    let mut cmd = asv_command();
    support::inject(&mut cmd, "crash-at=150");
    let o = asv_in_with(
        cmd,
        &repo(),
        &[
            "run",
            "config/circular.toml",
            "--lockstep",
            "--duration",
            "6",
            "--swap-at",
            "4=fuzzy-pid",
            "-q",
            "--out",
            out.to_str().expect("utf-8 path"),
        ],
    );
    assert_eq!(
        String::from_utf8_lossy(&o.stdout),
        format!("{}\n", out.display())
    );
    let info = RunInfo::read(&out).expect("run.json reads back");
    assert_eq!(info.mode.as_deref(), Some("lockstep"));
    let id = info.run_id.as_deref().expect("the session id");
    assert!(id.starts_with("asv_"), "{id}");
    assert!(
        info.scheduling.policy.starts_with("SCHED_"),
        "{:?}",
        info.scheduling
    );
    assert_eq!(
        timeline(&info),
        [
            (0, 149, "pid#1", "start"),
            (150, 399, "pid#3", "restart"),
            (400, 599, "fuzzy-pid#2", "swap"),
        ]
    );
    let reason = info.controller_timeline[1].reason.as_deref().expect("why");
    assert!(!reason.is_empty());
}

/// A tool's folder holds no run, so it moves its own link (`runs/latest-compare`,
/// `runs/latest-report`, `runs/latest-replay`) and `runs/latest` stays the newest run: the
/// commands a user types next (`asv report runs/latest`, `asv replay runs/latest`) still work
/// after a compare, a report or a replay.
#[test]
fn tool_folders_have_their_own_latest_and_runs_latest_stays_the_run() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let scenario = repo_file("config/circular.toml");
    let scenario = scenario.to_str().expect("utf-8 path");
    asv_in(tmp.path(), &["simulate", scenario, "--duration", "2", "-q"]);
    let runs = tmp.path().join("runs");
    let run = latest(&runs);
    asv_in(tmp.path(), &["compare", scenario, "--duration", "2"]);
    let compare = link(&runs, "latest-compare");
    let name = compare.to_str().expect("utf-8 name");
    assert!(is_named(name, "compare_circular"), "{name}");
    let info = RunInfo::read(&runs.join(&compare)).expect("run.json");
    assert_eq!(info.command, "compare");
    assert!(runs.join(&compare).join("scenario.toml").is_file());
    assert_eq!(
        latest(&runs),
        run,
        "a compare leaves runs/latest to the run"
    );
    let pid = runs.join(&compare).join("pid");
    let fuzzy = runs.join(&compare).join("fuzzy-pid");
    asv_in(
        tmp.path(),
        &[
            "report",
            pid.to_str().expect("utf-8"),
            fuzzy.to_str().expect("utf-8"),
        ],
    );
    let report = link(&runs, "latest-report");
    let name = report.to_str().expect("utf-8 name");
    assert!(is_named(name, "report"), "{name}");
    assert_eq!(
        RunInfo::read(&runs.join(&report))
            .expect("run.json")
            .command,
        "report"
    );
    asv_in(tmp.path(), &["replay", "runs/latest", "-q"]);
    let replay = link(&runs, "latest-replay");
    assert!(is_named(
        replay.to_str().expect("utf-8"),
        "replay_circular_recorded"
    ));
    // Each of these failed while a tool's folder took `runs/latest`.
    asv_in(tmp.path(), &["replay", "runs/latest", "-q"]);
    asv_in(tmp.path(), &["report", "runs/latest"]);
    assert_eq!(latest(&runs), run);
}

/// Every process's stderr comes to the terminal whole, behind its prefix, and is kept in the
/// run folder's `logs/` (0600), which `asv logs` prints: one process's, or all behind a
/// header each; a name that is no process is a usage error.
#[test]
fn each_process_has_its_log_in_the_run_folder_and_asv_logs_prints_it() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("run");
    let o = support::asv_command()
        .args([
            "run",
            "config/circular.toml",
            "--lockstep",
            "--duration",
            "2",
            "-q",
        ])
        .arg("--out")
        .arg(&out)
        .env("RUST_LOG", "info")
        .env("NO_COLOR", "1")
        .current_dir(repo())
        .stdin(std::process::Stdio::null())
        .output()
        .expect("asv runs");
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    for (log, prefix, says) in [
        ("plant", "[plant] ", "plant done"),
        ("controller", "[controller#1] ", "controller done"),
    ] {
        let path = out.join("logs").join(format!("{log}.log"));
        let text = fs::read_to_string(&path).unwrap_or_else(|e| panic!("{log}.log: {e}"));
        assert!(text.lines().all(|l| l.starts_with(prefix)), "{text}");
        assert!(text.contains(says), "{text}");
        use std::os::unix::fs::PermissionsExt;
        let mode = fs::metadata(&path).expect("stat").permissions().mode();
        assert_eq!(mode & 0o777, 0o600);
        // On the terminal, the same lines, whole.
        for l in text.lines() {
            assert!(err.lines().any(|e| e == l), "{l} not on stderr: {err}");
        }
        let shown = asv_in(tmp.path(), &["logs", out.to_str().expect("utf-8"), log]);
        assert_eq!(String::from_utf8_lossy(&shown.stdout), text);
    }
    assert!(
        !err.lines()
            .any(|l| l.contains("asv_node::") && !l.starts_with('[')),
        "a child's line without its prefix: {err}"
    );
    let all = asv_in(tmp.path(), &["logs", out.to_str().expect("utf-8")]);
    let all = String::from_utf8_lossy(&all.stdout).into_owned();
    for header in ["==> supervisor <==", "==> plant <==", "==> controller <=="] {
        assert!(all.contains(header), "{all}");
    }
    let bad = support::asv(&["logs", out.to_str().expect("utf-8"), "nope"]);
    assert_eq!(bad.status.code(), Some(2));
}
