//! `asv replay` end to end: a run replayed with its own controllers gives its commands to the
//! bit (in process, across processes with a swap and a restart, and through an external
//! binary); another controller gives its own answers to the recorded states; bad folders are
//! refused with exit 2.

mod support;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Output;

use support::{process_binaries, read_log, repo};

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn asv_in(cwd: &Path, args: &[&str]) -> Output {
    support::asv_command()
        .args(args)
        .current_dir(cwd)
        .stdin(std::process::Stdio::null())
        .output()
        .expect("asv starts")
}

fn utf8(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// Replays `dir` (`asv replay DIR ARGS --out <tmp>/NAME -q`); returns the output and folder.
fn replay(tmp: &Path, dir: &Path, name: &str, args: &[&str]) -> (Output, PathBuf) {
    let out = tmp.join(name);
    let mut all = vec!["replay", utf8(dir), "-q", "--out", utf8(&out)];
    all.extend(args);
    (asv_in(tmp, &all), out)
}

/// `replay.csv` as rows of fields, its header checked.
fn replay_rows(dir: &Path) -> Vec<csv::StringRecord> {
    let mut r = csv::Reader::from_path(dir.join("replay.csv")).expect("replay.csv");
    assert_eq!(
        r.headers()
            .expect("a header")
            .iter()
            .collect::<Vec<_>>()
            .join(","),
        asv::offline::replay::REPLAY_HEADER
    );
    r.records().map(|r| r.expect("a row")).collect()
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&fs::read_to_string(dir.join("replay.json")).expect("replay.json"))
        .expect("JSON")
}

/// Every replayed command equals the logged one, byte for byte as written, and every
/// difference is zero.
fn assert_reproduced(run: &Path, replayed: &Path) {
    let log = read_log(&run.join("log.csv"));
    let rows = replay_rows(replayed);
    assert_eq!(rows.len(), log.rows.len());
    let text = fs::read_to_string(run.join("log.csv")).expect("log.csv");
    for (line, row) in text.lines().skip(1).zip(&rows) {
        let f: Vec<&str> = line.split(',').collect();
        // tick, t, tau_x, tau_y, tau_psi and controller of the log, as written.
        let logged = [f[0], f[1], f[26], f[14], f[15], f[16]];
        let recorded = [&row[0], &row[1], &row[2], &row[3], &row[4], &row[5]];
        assert_eq!(recorded, logged, "the recorded side is the log's");
        assert_eq!(&row[6], f[26], "the same controller instance");
        assert_eq!(
            [&row[7], &row[8], &row[9]],
            [f[14], f[15], f[16]],
            "tick {}",
            f[0]
        );
        assert_eq!([&row[10], &row[11], &row[12]], ["0.0"; 3], "tick {}", f[0]);
    }
    let s = summary(replayed);
    assert_eq!(s["identical_ticks"], log.rows.len() as u64, "{s}");
    assert_eq!(s["first_difference"], serde_json::Value::Null);
}

#[test]
fn a_simulated_run_replays_to_the_bit_and_another_controller_does_not() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let run = support::record_in(
        tmp.path(),
        "simulate config/circular.toml --duration 20 --swap-at 8=fuzzy-pid",
    );
    let (o, own) = replay(tmp.path(), &run, "own", &["--tolerance", "0"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        String::from_utf8_lossy(&o.stdout),
        format!("{}\n", own.display())
    );
    assert_reproduced(&run, &own);
    let info = asv_run_folder::run_json::RunInfo::read(&own).expect("the replay's run.json");
    assert_eq!(info.command, "replay");
    assert!(own.join("scenario.toml").is_file());

    // The Fuzzy-PID on the PID's recorded states: tick 0 is the same state, so its command is
    // the one its own closed-loop run starts with; later ones differ from the recorded.
    let (o, fuzzy) = replay(
        tmp.path(),
        &run,
        "fuzzy",
        &["--controller", "fuzzy-pid", "--tolerance", "0"],
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("differ from the recorded ones by up to")
            && stderr(&o).contains("(more than --tolerance 0)"),
        "{}",
        stderr(&o)
    );
    let closed = support::record_in(
        &tmp.path().join("closed"),
        "simulate config/circular.toml --duration 1 --controller fuzzy-pid",
    );
    let closed_log = fs::read_to_string(closed.join("log.csv")).expect("log.csv");
    let first: Vec<&str> = closed_log
        .lines()
        .nth(1)
        .expect("tick 0")
        .split(',')
        .collect();
    let rows = replay_rows(&fuzzy);
    assert_eq!(
        [&rows[0][7], &rows[0][8], &rows[0][9]],
        [first[14], first[15], first[16]]
    );
    assert!(rows.iter().all(|r| &r[6] == "fuzzy-pid#1"));
    let s = summary(&fuzzy);
    assert!(
        s["identical_ticks"].as_u64().expect("a count") < 2000,
        "{s}"
    );
    // The difference column is replayed − recorded.
    for r in rows.iter().take(50) {
        for axis in 0..3 {
            let (rec, rep, d): (f64, f64, f64) = (
                r[3 + axis].parse().expect("a number"),
                r[7 + axis].parse().expect("a number"),
                r[10 + axis].parse().expect("a number"),
            );
            assert_eq!(d.to_bits(), (rep - rec).to_bits());
        }
    }
    // A loose tolerance passes.
    let (o, _) = replay(
        tmp.path(),
        &run,
        "loose",
        &["--controller", "fuzzy-pid", "--tolerance", "1e6"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn a_multiprocess_run_with_a_restart_and_a_swap_replays_to_the_bit() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let run = support::record_in_with(
        tmp.path(),
        "run config/circular.toml --lockstep --duration 10 --swap-at 6=fuzzy-pid",
        Some("crash-at=200"),
    );
    let (o, own) = replay(tmp.path(), &run, "own", &["--tolerance", "0"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_reproduced(&run, &own);
    assert_eq!(summary(&own)["recorded"], "pid#1 → pid#3 → fuzzy-pid#2");
}

#[test]
fn an_external_controller_replays_through_its_binary() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let bin = process_binaries().join("asv-fl-controller");
    let args = format!(
        "run config/circular.toml --lockstep --duration 5 --controller-bin {}",
        utf8(&bin)
    );
    let run = support::record_in(tmp.path(), &args);
    let (o, own) = replay(tmp.path(), &run, "own", &["--controller-bin", utf8(&bin)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_reproduced(&run, &own);
    // Without the binary the run's law cannot be rebuilt: refused before any folder is made.
    let (o, nothing) = replay(tmp.path(), &run, "nothing", &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("`feedback-linearization#1` is not built in"),
        "{}",
        stderr(&o)
    );
    assert!(!nothing.exists());
    // A binary that does not speak the replay protocol is bad input.
    let (o, _) = replay(tmp.path(), &run, "true", &["--controller-bin", "/bin/true"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("no replay hello"), "{}", stderr(&o));
}

#[test]
fn folders_that_cannot_be_replayed_are_refused_with_exit_2() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let run = support::record_in(tmp.path(), "simulate config/circular.toml --duration 1");
    let cases: Vec<(Vec<String>, String)> = vec![
        (
            vec!["replay".into(), utf8(&tmp.path().join("missing")).into()],
            "missing: No such file or directory".into(),
        ),
        (
            vec!["replay".into(), utf8(tmp.path()).into()],
            "not a finished run folder (no log.csv)".into(),
        ),
        (
            vec![
                "replay".into(),
                utf8(&run).into(),
                "--scenario".into(),
                utf8(&repo().join("config/lemniscate.toml")).into(),
            ],
            "log.csv: tick 0: the scenario gives".into(),
        ),
        (
            vec![
                "replay".into(),
                utf8(&run).into(),
                "--tolerance".into(),
                "-1".into(),
            ],
            "--tolerance: must be a finite number ≥ 0".into(),
        ),
    ];
    for (args, want) in cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = asv_in(tmp.path(), &args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(&want), "{args:?}: {}", stderr(&o));
    }
    // A folder without its scenario copy needs --scenario.
    fs::remove_file(run.join("scenario.toml")).expect("removing the copy");
    let o = asv_in(tmp.path(), &["replay", utf8(&run)]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("give --scenario FILE"),
        "{}",
        stderr(&o)
    );
    let (o, _) = replay(
        tmp.path(),
        &run,
        "with-scenario",
        &[
            "--scenario",
            utf8(&repo().join("config/circular.toml")),
            "--tolerance",
            "0",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
}

/// A misbehaving controller binary: a shell script in `dir` that first leaves a `sleep 300`
/// behind (its pid in `NAME.pid`, to see that nothing outlives the replay), says a line on
/// stderr, then runs `body`.
fn misbehaving(dir: &Path, name: &str, body: &str) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let path = dir.join(name);
    let text = format!(
        "#!/bin/sh\nsleep 300 &\necho $! > \"$0.pid\"\necho \"{name}: warming up\" >&2\n{body}\n"
    );
    fs::write(&path, text).expect("the script");
    fs::set_permissions(&path, fs::Permissions::from_mode(0o700)).expect("chmod");
    path
}

/// Whether process `pid` is gone (or a zombie nobody has reaped yet, which runs no more).
fn gone(pid: u32) -> bool {
    match fs::read_to_string(format!("/proc/{pid}/stat")) {
        Err(_) => true,
        Ok(stat) => stat
            .rsplit_once(')')
            .is_some_and(|(_, rest)| rest.trim_start().starts_with(['Z', 'X'])),
    }
}

/// Replays a short run through `body`'s script: exit 1 within `within`, the `error:` line
/// names the binary and says `says`, carries the script's stderr, and its `sleep` is gone.
fn assert_replay_fails(name: &str, body: &str, says: &str, within: std::time::Duration) {
    let tmp = tempfile::tempdir().expect("temp dir");
    let run = support::record_in(tmp.path(), "simulate config/circular.toml --duration 1");
    let bin = misbehaving(tmp.path(), name, body);
    let out = tmp.path().join("out");
    let args = [
        "replay",
        utf8(&run),
        "-q",
        "--out",
        utf8(&out),
        "--controller-bin",
        utf8(&bin),
    ];
    let started = std::time::Instant::now();
    let o = support::asv_within(&args, tmp.path(), std::time::Duration::from_secs(30));
    let took = started.elapsed();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    let line = e.lines().next().unwrap_or_default();
    assert!(
        line.starts_with(&format!("error: --controller-bin {}: ", bin.display())),
        "{e}"
    );
    assert!(line.contains(says), "`{says}` not in: {e}");
    assert!(
        e.contains(&format!("\n  | {name}: warming up")),
        "its stderr: {e}"
    );
    assert!(took < within, "{name}: took {took:?}");
    let pid: u32 = fs::read_to_string(tmp.path().join(format!("{name}.pid")))
        .expect("the script wrote its sleep's pid")
        .trim()
        .parse()
        .expect("a pid");
    let until = std::time::Instant::now() + std::time::Duration::from_secs(2);
    while !gone(pid) && std::time::Instant::now() < until {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(gone(pid), "{name}: its sleep {pid} outlived the replay");
}

#[test]
fn a_binary_that_never_says_hello_is_killed_after_the_hello_deadline() {
    assert_replay_fails("mute", "exec sleep 300", &no_hello(), secs(15));
}

#[test]
fn a_binary_that_echoes_its_input_is_killed_after_the_hello_deadline() {
    assert_replay_fails("echo", "exec cat", &no_hello(), secs(15));
}

#[test]
fn a_binary_that_goes_silent_after_its_hello_misses_the_reply_deadline() {
    let body = "printf 'ASVRPL01\\006silent'\nexec sleep 300";
    let says = format!(
        "tick 0: did not reply within {} s",
        asv::offline::replay::REPLY_WITHIN.as_secs()
    );
    assert_replay_fails("silent", body, &says, secs(12));
}

#[test]
fn a_binary_that_floods_its_output_is_stopped_at_the_first_unasked_byte() {
    let body = "printf 'ASVRPL01\\005flood'\nexec yes";
    // Caught before the next frame once the flood has begun (tick 0 or 1, as it fills the
    // pipe): its bytes are never held beyond one reply.
    let says = "wrote output it was not asked for";
    assert_replay_fails("flood", body, says, secs(10));
}

#[test]
fn a_binary_that_answers_but_ignores_the_end_of_its_input_misses_the_exit_deadline() {
    let real = process_binaries().join("asv-fl-controller");
    let body = format!("\"{}\" \"$@\"\nexec sleep 300", utf8(&real));
    let says = format!(
        "did not exit within {} s after the end of its input",
        asv::offline::replay::EXIT_WITHIN.as_secs()
    );
    assert_replay_fails("deaf", &body, &says, secs(15));
}

/// What a binary that says no hello in time is told.
fn no_hello() -> String {
    let limit = asv::offline::replay::HELLO_WITHIN.as_secs();
    format!("did not say hello within {limit} s")
}

fn secs(s: u64) -> std::time::Duration {
    std::time::Duration::from_secs(s)
}
