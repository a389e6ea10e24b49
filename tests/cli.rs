//! What users of clap tools expect of `asv`: completion scripts, manual pages, the
//! environment and exit codes in `--help`, and no colour escapes where nobody asked for them.

mod support;

use support::asv;

fn stdout(args: &[&str]) -> String {
    let o = asv(args);
    assert!(
        o.status.success(),
        "asv {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).expect("UTF-8 output")
}

#[test]
fn completion_scripts_name_every_subcommand() {
    let bash = stdout(&["completions", "bash"]);
    assert!(
        bash.contains("_asv()") && bash.contains("complete -F _asv"),
        "{bash}"
    );
    let zsh = stdout(&["completions", "zsh"]);
    assert!(zsh.starts_with("#compdef asv"), "{zsh}");
    let fish = stdout(&["completions", "fish"]);
    for sub in [
        "simulate", "run", "report", "compare", "swap", "status", "bench",
    ] {
        assert!(bash.contains(sub), "bash: {sub}");
        assert!(
            fish.contains(&format!("-a \"{sub}\"")),
            "fish: {sub}\n{fish}"
        );
    }
    // Options too: `asv run --lockstep` completes.
    assert!(bash.contains("--lockstep") && zsh.contains("--lockstep"));
    let o = asv(&["completions", "tcsh"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "an unknown shell is a usage error"
    );
}

#[test]
fn manual_pages_exist_for_asv_and_each_subcommand() {
    let page = stdout(&["man"]);
    assert!(page.contains(".TH asv 1"), "{page}");
    assert!(
        page.contains("RUST_LOG") && page.contains("NO_COLOR"),
        "{page}"
    );
    // The environment and the exit codes have the sections man pages have, not EXTRA.
    assert!(page.contains(".SH ENVIRONMENT") && page.contains(".SH \"EXIT STATUS\""));
    assert!(!page.contains(".SH EXTRA"), "{page}");
    let run = stdout(&["man", "run"]);
    assert!(run.contains(".TH asv-run 1"), "{run}");
    // Its NAME is the page's (it read `run`), its synopsis keeps the options' values.
    assert!(run.contains(".SH NAME\nasv\\-run \\- "), "{run}");
    assert!(
        run.contains("[\\fB\\-\\-duration\\fR <\\fIDURATION\\fR>]"),
        "{run}"
    );
    assert!(run.contains("\\-\\-lockstep"), "{run}");
    let o = asv(&["man", "nope"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.starts_with("error: invalid value 'nope'"), "{err}");
    assert!(err.contains("possible values: simulate, run,"), "{err}");
    // The pages are what `asv man <TAB>` offers.
    let bash = stdout(&["completions", "bash"]);
    assert!(
        bash.contains("opts=\"-h --help simulate run report compare swap"),
        "{bash}"
    );
}

#[test]
fn help_states_the_environment_and_the_exit_codes() {
    let help = stdout(&["--help"]);
    for needle in [
        "RUST_LOG",
        "NO_COLOR",
        "Exit status:",
        "  2    bad input",
        "  130  interrupted",
    ] {
        assert!(help.contains(needle), "{needle}: {help}");
    }
}

/// Logs to a pipe carry no ANSI escapes, from asv and from the processes it starts; nor on a
/// terminal with NO_COLOR set (not testable here without a terminal: the same function
/// decides both).
/// Fault injection is the tests' build of the controllers ([`support::inject`]): `asv`
/// itself has no flag for it, hidden or not, and a controller has no `--fault`.
#[test]
fn asv_has_no_fault_flag_and_the_controller_no_fault_argument() {
    let o = asv(&[
        "run",
        "config/circular.toml",
        "--inject-fault",
        "crash-at=1",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("unexpected argument '--inject-fault'"),
        "{err}"
    );
    let controller = support::process_binaries().join("asv-controller");
    let o = std::process::Command::new(controller)
        .args(["--prefix", "p", "--scenario", "s.toml", "--kind", "pid"])
        .args(["--fault", "crash-at=1"])
        .output()
        .expect("asv-controller starts");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("unexpected argument '--fault'"), "{err}");
}

#[test]
fn logs_to_a_pipe_have_no_colour_escapes() {
    let out = tempfile::tempdir().expect("temp dir");
    let o = support::asv_command()
        .args([
            "run",
            "config/circular.toml",
            "--lockstep",
            "--duration",
            "1",
            "-q",
            "--out",
        ])
        .arg(out.path().join("run"))
        .current_dir(support::repo())
        .env("RUST_LOG", "asv=debug,asv_node=debug,asv_ipc=debug")
        .output()
        .expect("asv run starts");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("DEBUG"), "debug logs were asked for: {err}");
    assert!(err.contains("asv_node"), "the processes' logs too: {err}");
    assert!(!err.contains('\u{1b}'), "{err}");
}

/// `asv status --json` of a live realtime run: its mode, length, progress, controller and
/// output folder; `--watch` prints again, one JSON array a line; a bad period is refused.
#[test]
fn status_json_follows_a_running_session() {
    use std::process::Stdio;
    use std::time::{Duration, Instant};
    let out = tempfile::tempdir().expect("temp dir");
    let dir = out.path().join("run");
    let mut cmd = support::asv_command();
    cmd.args([
        "run",
        "config/circular.toml",
        "--duration",
        "30",
        "-q",
        "--out",
    ])
    .arg(&dir)
    .current_dir(support::repo())
    .stdin(Stdio::null())
    .stdout(Stdio::null())
    .stderr(Stdio::null());
    let (mut guard, prefix) = support::spawn_loop(&mut cmd);
    let entry = |json: &serde_json::Value| {
        json.as_array()
            .and_then(|a| a.iter().find(|s| s["run"] == prefix.as_str()).cloned())
    };
    let deadline = Instant::now() + Duration::from_secs(60);
    let s = loop {
        let o = support::asv(&["status", "--json"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let json: serde_json::Value = serde_json::from_slice(&o.stdout).expect("a JSON array");
        // Figures are refreshed every second; wait for the first with the folder in it.
        if let Some(s) =
            entry(&json).filter(|s| s["tick"].as_u64() > Some(0) && !s["out"].is_null())
        {
            break s;
        }
        assert!(
            Instant::now() < deadline,
            "never listed with figures: {json}"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    assert_eq!(s["mode"], "realtime");
    assert_eq!(s["ticks"], 3000);
    assert_eq!(s["controller"], "pid#1");
    assert_eq!(s["pid"], guard.0.as_ref().expect("the supervisor").id());
    assert_eq!(s["out"], dir.to_str().expect("UTF-8 path"));
    // The folder is known from tick 0 on, not from the first row, which waits 1024 ticks for
    // the tick's samples to settle (`out` was null for the first ~11 s).
    assert!(s["tick"].as_u64() < Some(1024), "{s}");
    assert!(
        dir.join("run.json").is_file(),
        "the folder exists, described"
    );
    assert!(
        s["deadline_misses"].is_u64() && s["wake_p99_us"].is_f64(),
        "{s}"
    );

    // --watch: a line per period until stopped.
    let mut watch = support::asv_command()
        .args(["status", "--json", "--watch", "0.2"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("asv status --watch starts");
    std::thread::sleep(Duration::from_millis(900));
    let _ = watch.kill();
    let o = watch.wait_with_output().expect("asv status --watch ends");
    let lines: Vec<&str> = std::str::from_utf8(&o.stdout)
        .expect("UTF-8")
        .lines()
        .collect();
    assert!(lines.len() >= 2, "{lines:?}");
    for l in &lines {
        let json: serde_json::Value = serde_json::from_str(l).expect("each line a JSON array");
        assert!(entry(&json).is_some(), "{l}");
    }
    let o = support::asv(&["status", "--watch", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).starts_with("error: --watch: must be between"));

    support::kill(guard.0.as_ref().expect("the supervisor").id(), libc::SIGINT);
    let o = guard
        .0
        .take()
        .expect("the supervisor")
        .wait_with_output()
        .expect("run ends");
    assert_eq!(o.status.code(), Some(130));
}

/// `asv simulate … | head -0` and `asv run … | head -0`: a closed stdout is no failure. The
/// command ends as it would have (exit 0, no panic) and the run still writes its folder.
#[test]
fn a_closed_stdout_is_a_quiet_exit_and_the_run_still_writes_its_folder() {
    let out = tempfile::tempdir().expect("temp dir");
    for sub in ["simulate", "run"] {
        let dir = out.path().join(sub);
        let (reader, writer) = std::io::pipe().expect("a pipe");
        drop(reader); // what `head -0` does at once
        let mut cmd = support::asv_command();
        cmd.args([sub, "config/circular.toml", "--duration", "1"]);
        if sub == "run" {
            cmd.arg("--lockstep");
        }
        let o = cmd
            .arg("--out")
            .arg(&dir)
            .current_dir(support::repo())
            .stdin(std::process::Stdio::null())
            .stdout(writer)
            .output()
            .expect("asv starts");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "asv {sub}: {err}");
        assert!(!err.contains("panicked"), "asv {sub}: {err}");
        let log = std::fs::read_to_string(dir.join("log.csv")).expect("log.csv written");
        assert_eq!(
            log.lines().count(),
            101,
            "asv {sub}: a header and 100 ticks"
        );
        assert!(dir.join("metrics.json").is_file(), "asv {sub}");
    }
}

/// A registry entry whose run id is not one (a path) is never used: `asv status` names the
/// entry and the id, and removes it.
#[test]
fn a_registry_entry_whose_run_id_is_a_path_is_named_and_removed() {
    use std::os::unix::fs::PermissionsExt;
    let rt = tempfile::tempdir().expect("temp dir");
    std::fs::set_permissions(rt.path(), std::fs::Permissions::from_mode(0o700)).expect("chmod");
    let dir = rt.path().join("asv");
    std::fs::create_dir(&dir).expect("registry folder");
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).expect("chmod");
    let entry = dir.join("evil.json");
    let text = r#"{"run":"/etc/passwd","pid":1,"start_time":1,"exe":"/bin/true","scenario":"x","controller":"pid#1","started":1}"#;
    std::fs::write(&entry, text).expect("entry");
    let o = support::asv_command()
        .arg("status")
        .env("XDG_RUNTIME_DIR", rt.path())
        .output()
        .expect("asv status");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains(&entry.display().to_string()) && err.contains("\"/etc/passwd\""),
        "{err}"
    );
    assert!(!entry.exists(), "removed");
}

/// A mistyped subcommand gets a tip even where clap's own similarity finds none (two letters
/// swapped), still as a usage error.
#[test]
fn a_mistyped_subcommand_gets_a_tip() {
    for (typo, meant) in [
        ("rnu", "run"),
        ("stauts", "status"),
        ("smiulate", "simulate"),
    ] {
        let o = asv(&[typo]);
        assert_eq!(o.status.code(), Some(2));
        let err = String::from_utf8_lossy(&o.stderr);
        let tip = err.lines().find(|l| l.contains("tip:")).unwrap_or_default();
        assert!(tip.contains(&format!("'{meant}'")), "{typo}: {err}");
    }
    let o = asv(&["xyzzy"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!String::from_utf8_lossy(&o.stderr).contains("tip:"));
}

/// A shipped scenario is named by its name from any folder (`asv simulate circular`); a bare
/// name that is no file and no shipped scenario is a usage error that lists the shipped ones.
#[test]
fn shipped_scenarios_are_found_by_name_from_anywhere() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("out");
    let mut cmd = support::asv_command();
    let o = cmd
        .args(["simulate", "circular", "--duration", "1", "-q", "--out"])
        .arg(&out)
        .current_dir(tmp.path())
        .output()
        .expect("asv starts");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let copy = std::fs::read_to_string(out.join("scenario.toml")).expect("scenario.toml");
    let shipped = std::fs::read_to_string(support::repo_file("config/circular.toml"))
        .expect("config/circular.toml");
    assert_eq!(copy, shipped);
    let o = support::asv_command()
        .args(["simulate", "circlar"])
        .current_dir(tmp.path())
        .output()
        .expect("asv starts");
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("no such file, nor a shipped scenario (shipped: circular,")
            && err.contains("lemniscate"),
        "{err}"
    );
}

/// `--help` is read by people, not rustdoc: no link markup leaks into it.
#[test]
fn help_texts_hold_no_rustdoc_markup() {
    for sub in [
        "simulate", "run", "bench", "swap", "join", "replay", "tune", "study",
    ] {
        let help = stdout(&[sub, "--help"]);
        assert!(!help.contains("[`"), "asv {sub} --help: {help}");
    }
    let run = stdout(&["run", "--help"]);
    assert!(run.contains("poll until 200 µs after it"), "{run}");
    assert_eq!(
        asv_node::controller::instance::HYBRID_SPIN,
        std::time::Duration::from_micros(200),
        "the help's figure is HYBRID_SPIN"
    );
}

/// `asv status` lists every controller of a session with its state, as `ros2 control
/// list_controllers` does: the active one, and a scheduled swap's standby, which runs (and
/// shadows) from the start.
#[test]
fn status_lists_the_active_controller_and_the_standby() {
    use std::process::Stdio;
    use std::time::{Duration, Instant};
    let out = tempfile::tempdir().expect("temp dir");
    let mut cmd = support::asv_command();
    cmd.args(["run", "config/circular.toml", "--duration", "30", "-q"])
        .args(["--swap-at", "25=fuzzy-pid", "--out"])
        .arg(out.path().join("run"))
        .current_dir(support::repo())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let (mut guard, prefix) = support::spawn_loop(&mut cmd);
    let deadline = Instant::now() + Duration::from_secs(60);
    let controllers = loop {
        let o = support::asv(&["status", "--json"]);
        let json: serde_json::Value = serde_json::from_slice(&o.stdout).expect("a JSON array");
        let listed = json.as_array().and_then(|a| {
            a.iter()
                .find(|s| s["run"] == prefix.as_str())
                .map(|s| s["controllers"].clone())
        });
        if let Some(c) = listed.filter(|c| c.as_array().is_some_and(|a| a.len() == 2)) {
            break c;
        }
        assert!(Instant::now() < deadline, "never listed: {json}");
        std::thread::sleep(Duration::from_millis(100));
    };
    let (active, standby) = (&controllers[0], &controllers[1]);
    assert_eq!(active["controller"], "pid#1", "{controllers}");
    assert_eq!(active["state"], "active");
    assert_eq!(active["origin"], "initial");
    assert_eq!(standby["controller"], "fuzzy-pid#2", "{controllers}");
    assert_eq!(standby["state"], "standby");
    assert_eq!(standby["origin"], "swap");
    assert!(
        active["pid"].is_u64() && standby["pid"].is_u64(),
        "{controllers}"
    );
    let text = String::from_utf8_lossy(&support::asv(&["status"]).stdout).into_owned();
    assert!(
        text.lines()
            .any(|l| l.contains("fuzzy-pid#2") && l.contains("standby")),
        "{text}"
    );
    support::kill(guard.0.as_ref().expect("the supervisor").id(), libc::SIGINT);
    let _ = guard.0.take().expect("the supervisor").wait();
}
