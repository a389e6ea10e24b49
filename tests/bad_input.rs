//! No input may abort, hang or exhaust the machine: files that are not regular files, files
//! too large, runs too long, too many sub-steps and swaps that cannot happen are each refused
//! with exit 2 and one line `error: file: key: reason`, before anything runs.

mod support;

use std::path::Path;
use std::process::Output;
use std::time::Duration;

use asv_node::scenario::{Scenario, MAX_FILE_BYTES, MAX_SCHEDULED_SWAPS, MAX_TICKS_PER_RUN};
use support::{asv, read_log, repo, repo_file};

fn asv_within(args: &[&str], limit: Duration) -> Output {
    support::asv_within(args, &repo(), limit)
}

/// Asserts exit 2 and exactly `error: <message>` on stderr, nothing on stdout.
fn assert_refused(o: &Output, message: &str) {
    assert_exit_2_saying(o, &format!("error: {message}\n"));
}

/// Asserts a usage error from the command-line parser: exit 2, exactly `error: <message>`
/// and clap's pointer to the help on stderr, nothing on stdout.
fn assert_usage_error(o: &Output, message: &str) {
    assert_exit_2_saying(
        o,
        &format!("error: {message}\n\nFor more information, try '--help'.\n"),
    );
}

/// Asserts exit 2, exactly `stderr` on stderr and nothing on stdout.
fn assert_exit_2_saying(o: &Output, stderr: &str) {
    let got = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{got}");
    assert_eq!(got, stderr);
    assert!(
        o.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}

fn utf8(p: &Path) -> &str {
    p.to_str().expect("utf-8 temp path")
}

/// `asv simulate FILE --out <fresh dir>`, within 30 s; the output folder must stay unwritten.
fn simulate_file(file: &Path) -> Output {
    let out = tempfile::tempdir().expect("temp dir");
    let dir = out.path().join("run");
    let o = asv_within(
        &["simulate", utf8(file), "-q", "--out", utf8(&dir)],
        Duration::from_secs(30),
    );
    assert!(
        !dir.exists(),
        "nothing may be written for a refused scenario"
    );
    o
}

/// The shipped circular scenario with `old` replaced by `new` (exactly once).
fn circular_with(old: &str, new: &str) -> String {
    let text = std::fs::read_to_string(repo_file("config/circular.toml")).expect("shipped file");
    assert_eq!(text.matches(old).count(), 1, "{old}");
    text.replacen(old, new, 1)
}

#[test]
fn a_fifo_as_scenario_is_refused_without_blocking() {
    let dir = tempfile::tempdir().expect("temp dir");
    let fifo = dir.path().join("scenario.toml");
    let c = std::ffi::CString::new(utf8(&fifo)).expect("no NUL in the path");
    // SAFETY: `c` is a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0, "mkfifo");
    // Nobody ever writes to it: opening it for reading in the ordinary way would block.
    let o = simulate_file(&fifo);
    assert_refused(
        &o,
        &format!(
            "{}: (file): not a regular file (a named pipe)",
            fifo.display()
        ),
    );
    // Through a symlink too: the opened file is examined, not the name.
    let link = dir.path().join("link.toml");
    std::os::unix::fs::symlink(&fifo, &link).expect("symlink");
    let o = simulate_file(&link);
    assert_refused(
        &o,
        &format!(
            "{}: (file): not a regular file (a named pipe)",
            link.display()
        ),
    );
}

#[test]
fn dev_zero_as_scenario_is_refused_without_reading_it() {
    let message = "/dev/zero: (file): not a regular file (a character device)";
    assert_refused(&simulate_file(Path::new("/dev/zero")), message);
    // The loop processes load the scenario the same way; `asv run` refuses before starting
    // any of them.
    let o = asv_within(
        &["run", "/dev/zero", "--lockstep", "-q"],
        Duration::from_secs(30),
    );
    assert_refused(&o, message);
}

#[test]
fn a_folder_as_scenario_is_refused() {
    let dir = tempfile::tempdir().expect("temp dir");
    let o = simulate_file(dir.path());
    assert_refused(
        &o,
        &format!(
            "{}: (file): not a regular file (a folder)",
            dir.path().display()
        ),
    );
}

#[test]
fn a_file_over_the_size_limit_is_refused_and_one_at_it_loads() {
    let dir = tempfile::tempdir().expect("temp dir");
    let base = std::fs::read_to_string(repo_file("config/circular.toml")).expect("shipped file");
    let pad = |to: u64| {
        let mut text = base.clone();
        text.push('#');
        while (text.len() as u64) < to {
            text.push('x');
        }
        text.push('\n');
        text
    };
    let at_limit = dir.path().join("at_limit.toml");
    std::fs::write(&at_limit, pad(MAX_FILE_BYTES - 1)).expect("write");
    assert_eq!(
        std::fs::metadata(&at_limit).expect("stat").len(),
        MAX_FILE_BYTES
    );
    Scenario::load(&at_limit).expect("a file of exactly the limit loads");

    let over = dir.path().join("over.toml");
    std::fs::write(&over, pad(MAX_FILE_BYTES)).expect("write");
    let o = simulate_file(&over);
    assert_refused(
        &o,
        &format!(
            "{}: (file): is 1048577 bytes; a scenario file may have at most 1048576 bytes (1 MiB)",
            over.display()
        ),
    );
}

#[test]
fn a_file_that_is_not_utf8_is_refused() {
    let dir = tempfile::tempdir().expect("temp dir");
    let file = dir.path().join("latin1.toml");
    let mut bytes = b"name = \"caf".to_vec();
    bytes.extend([0xE9, b'"', b'\n']);
    std::fs::write(&file, bytes).expect("write");
    let o = simulate_file(&file);
    assert_refused(
        &o,
        &format!(
            "{}: (file): is not UTF-8 text (invalid byte at offset 11)",
            file.display()
        ),
    );
}

#[test]
fn a_missing_file_is_refused() {
    let o = asv(&["simulate", "config/no-such-file.toml"]);
    assert_refused(
        &o,
        "config/no-such-file.toml: (file): cannot open: No such file or directory",
    );
}

#[test]
fn duration_beyond_the_tick_limit_is_refused_on_the_command_line() {
    for command in ["simulate", "run", "compare", "bench"] {
        let o = asv_within(
            &[command, "config/circular.toml", "--duration", "1e9"],
            Duration::from_secs(30),
        );
        assert_refused(
            &o,
            "config/circular.toml: --duration: 1e9 s at dt 0.01 s is 1e11 ticks; at most 10000000 ticks per run",
        );
    }
}

#[test]
fn the_tick_limit_is_inclusive() {
    let s = Scenario::load(&repo_file("config/circular.toml")).expect("shipped file");
    let longest = MAX_TICKS_PER_RUN as f64 * s.dt;
    let at_limit = s.clone().with_duration(longest).expect("exactly the limit");
    assert_eq!(at_limit.ticks(), MAX_TICKS_PER_RUN);
    let one_more = longest + s.dt;
    let err = s
        .with_duration(one_more)
        .expect_err("one tick more is refused");
    assert_eq!(err.key, "--duration");
    assert_eq!(
        err.reason,
        "100000.01 s at dt 0.01 s is 10000001 ticks; at most 10000000 ticks per run"
    );
}

#[test]
fn the_largest_substeps_and_the_dt_limits_load() {
    let path = Path::new("limits.toml");
    let substeps = circular_with("substeps = 1 ", "substeps = 1000 ");
    assert_eq!(
        Scenario::parse(path, &substeps)
            .expect("1000 sub-steps")
            .substeps,
        1000
    );
    for dt in ["1e-4", "1.0"] {
        let text = circular_with("dt = 0.01 ", &format!("dt = {dt} ")).replacen(
            "hang_timeout = 1.0 ",
            "hang_timeout = 2.0 ",
            1,
        );
        let s = Scenario::parse(path, &text).unwrap_or_else(|e| panic!("dt {dt}: {e}"));
        assert_eq!(s.dt, dt.parse::<f64>().expect("a number"));
    }
}

#[test]
fn huge_substeps_are_refused_before_any_process_starts() {
    // Before the limit, lockstep blamed (and restarted) the controller for the plant's hang.
    let o = asv_within(
        &[
            "run",
            "tests/scenarios/invalid/substeps_huge.toml",
            "--lockstep",
            "-q",
        ],
        Duration::from_secs(30),
    );
    assert_refused(
        &o,
        "tests/scenarios/invalid/substeps_huge.toml: simulation.substeps: must be a whole number from 1 to 1000, got 1000000000",
    );
}

#[test]
fn swap_at_beyond_duration_is_refused_after_duration_applies() {
    // --duration shortens the run first; the swap is then beyond its end.
    for command in ["simulate", "run"] {
        let o = asv_within(
            &[
                command,
                "config/circular.toml",
                "--duration",
                "10",
                "--swap-at",
                "20=pid",
            ],
            Duration::from_secs(30),
        );
        assert_refused(
            &o,
            "config/circular.toml: --swap-at: 20=pid: 20 s is tick 2000, after the run's last tick 999 (10 s); a scheduled swap must come before the end",
        );
    }
    // --duration lengthens it: the same swap now fits (in process, nothing is run).
    let s = Scenario::load(&repo_file("config/circular.toml"))
        .expect("shipped file")
        .with_duration(200.0)
        .and_then(|s| s.with_swaps(&["150=fuzzy-pid".to_string()]))
        .expect("a swap inside the longer run");
    assert_eq!(s.swaps_in_run().len(), 1);
    assert_eq!(s.swaps_in_run()[0].tick, 15_000);
}

#[test]
fn a_file_swap_ruled_out_by_a_shorter_duration_is_refused() {
    let o = asv(&[
        "simulate",
        "tests/scenarios/valid/with_swaps.toml",
        "--duration",
        "1.2",
    ]);
    assert_refused(
        &o,
        "tests/scenarios/valid/with_swaps.toml: --duration: swap[1].at: 1.5 s is tick 150, after the run's last tick 119 (--duration 1.2 s); a scheduled swap must come before the end",
    );
    // asv compare runs each controller alone: the file's swaps do not apply there.
    let out = tempfile::tempdir().expect("temp dir");
    let o = asv(&[
        "compare",
        "tests/scenarios/valid/with_swaps.toml",
        "--duration",
        "1.2",
        "--out",
        utf8(out.path()),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn swap_at_closer_than_the_lead_time_is_refused() {
    let o = asv(&[
        "simulate",
        "config/circular.toml",
        "--swap-at",
        "0.2=fuzzy-pid",
    ]);
    assert_refused(
        &o,
        "config/circular.toml: --swap-at: 0.2=fuzzy-pid: 0.2 s is tick 20; a scheduled swap must come at least 25 ticks (0.25 s) after the start, so that the standby controller is ready and warm",
    );
    // At the lead time exactly it is accepted.
    let s = Scenario::load(&repo_file("config/circular.toml"))
        .expect("shipped file")
        .with_swaps(&["0.25=fuzzy-pid".to_string()])
        .expect("a swap at the lead time");
    assert_eq!(s.swaps_in_run()[0].tick, 25);
}

#[test]
fn swap_at_syntax_errors_are_usage_errors() {
    // The form is checked by the command line, before the scenario is read; what depends on
    // the run (its end, the lead time, other swaps) is the scenario's, in the tests above.
    let cases = [
        ("30", "expected SECONDS=KIND (e.g. 30=fuzzy-pid)"),
        (
            "soon=pid",
            "expected a number of seconds before '=', got \"soon\"",
        ),
        ("=pid", "expected a number of seconds before '=', got \"\""),
        (
            "-5=pid",
            "the time must be a positive number of seconds, got -5",
        ),
        (
            "nan=pid",
            "the time must be a positive number of seconds, got NaN",
        ),
        (
            "30=lqr",
            "unknown controller `lqr` (expected pid or fuzzy-pid)",
        ),
        ("30=", "expected pid or fuzzy-pid after '='"),
    ];
    for (spec, reason) in cases {
        // `--swap-at=SPEC`, so that "-5=pid" is not taken for an option.
        let arg = format!("--swap-at={spec}");
        for command in ["simulate", "run"] {
            let o = asv(&[command, "config/circular.toml", &arg]);
            assert_usage_error(
                &o,
                &format!("invalid value '{spec}' for '--swap-at <S=KIND>': {reason}"),
            );
        }
    }
}

#[test]
fn an_unknown_controller_is_a_usage_error() {
    let reason = "unknown controller `lqr` (expected pid or fuzzy-pid)";
    for command in ["simulate", "run"] {
        let o = asv(&[command, "config/circular.toml", "--controller", "lqr"]);
        assert_usage_error(
            &o,
            &format!("invalid value 'lqr' for '--controller <CONTROLLER>': {reason}"),
        );
    }
    // Refused before any session is looked for.
    let o = asv(&["swap", "lqr"]);
    assert_usage_error(&o, &format!("invalid value 'lqr' for '[KIND]': {reason}"));
    // The names are exact, as in scenario files and log.csv.
    let o = asv(&["swap", "PID"]);
    assert_usage_error(
        &o,
        "invalid value 'PID' for '[KIND]': unknown controller `PID` (expected pid or fuzzy-pid)",
    );
    // A kind may be left out only for a binary that names its own law.
    let o = asv(&["swap"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr)
            .starts_with("error: the following required arguments were not provided:\n  <KIND>\n"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn swap_at_with_spaces_around_its_parts_is_accepted() {
    // The scenario reads `S=KIND` trimmed; the command line's check must not be stricter.
    let out = tempfile::tempdir().expect("temp dir");
    let dir = out.path().join("run");
    let o = asv(&[
        "simulate",
        "config/circular.toml",
        "--duration",
        "1",
        "--swap-at",
        " 0.5 = fuzzy-pid ",
        "-q",
        "--out",
        utf8(&dir),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let log = read_log(&dir.join("log.csv"));
    assert_eq!(log.rows[49].controller, "pid#1");
    assert_eq!(log.rows[50].controller, "fuzzy-pid#2", "swapped at tick 50");
}

#[test]
fn swap_at_colliding_with_a_file_swap_or_too_many_is_refused() {
    let o = asv(&[
        "simulate",
        "tests/scenarios/valid/with_swaps.toml",
        "--swap-at",
        "1.0=pid",
    ]);
    assert_refused(
        &o,
        "tests/scenarios/valid/with_swaps.toml: --swap-at: two swaps at the same tick 100; give each its own time",
    );
    let specs: Vec<String> = (0..=MAX_SCHEDULED_SWAPS)
        .map(|i| format!("{}=pid", 10 + i))
        .collect();
    let mut args = vec!["simulate", "config/circular.toml"];
    for s in &specs {
        args.extend(["--swap-at", s.as_str()]);
    }
    let o = asv(&args);
    assert_refused(
        &o,
        "config/circular.toml: --swap-at: 17 scheduled swaps with the scenario's [[swap]] entries; at most 16 per run (each is a standby controller process)",
    );
}

#[test]
fn a_swap_to_the_active_kind_is_a_swap() {
    // Allowed on purpose: it replaces the controller process, and the hand-over continues
    // the same law exactly.
    let s = Scenario::load(&repo_file("config/circular.toml"))
        .expect("shipped file")
        .with_swaps(&["30=pid".to_string()])
        .expect("pid to pid");
    assert_eq!(s.default_controller.name(), "pid");
    assert_eq!(s.swaps_in_run().len(), 1);
}

#[test]
fn every_truncation_of_a_scenario_is_refused_in_words_without_panicking() {
    // Cut anywhere, a file is refused with a key and a reason in words: never a panic.
    let text = std::fs::read_to_string(repo_file("config/lemniscate.toml")).expect("shipped");
    let path = Path::new("cut.toml");
    let mut refused = 0;
    // Every fifth byte keeps the test quick in a debug build; the cuts still fall in every
    // table, key, number, string and array of the file.
    for end in (0..text.len())
        .step_by(5)
        .filter(|i| text.is_char_boundary(*i))
    {
        let Err(e) = Scenario::parse(path, &text[..end]) else {
            continue;
        };
        refused += 1;
        assert!(!e.key.is_empty() && !e.reason.is_empty(), "{end}: {e}");
        for jargon in ["variant", "struct", "enum", "invalid type", "field", "f64"] {
            assert!(!e.reason.contains(jargon), "{end}: {e}");
        }
    }
    assert!(refused > text.len() / 10, "{refused}");
    Scenario::parse(path, &text).expect("the whole file loads");
}

/// A loop process that refuses its input before tick 0 (here the controller, a fault it does
/// not know) ends the run at once with exit 2 and its own message, instead of being restarted
/// into the same refusal until the start-up times out; nothing is written.
#[test]
fn a_process_refusing_its_input_before_the_start_ends_the_run_with_exit_2() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("run");
    let mut cmd = support::asv_command();
    support::inject(&mut cmd, "bogus=1");
    let o = support::asv_within_cmd(
        cmd,
        &[
            "run",
            "config/circular.toml",
            "--lockstep",
            "-q",
            "--out",
            utf8(&out),
        ],
        &repo(),
        Duration::from_secs(60),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("unknown fault bogus"), "{err}");
    assert!(
        err.contains("error: before tick 0: controller (pid ")
            && err.contains("refused its input (exit code 2)"),
        "{err}"
    );
    assert_eq!(
        err.matches("unknown fault").count(),
        1,
        "not restarted: {err}"
    );
    assert!(!out.exists(), "nothing written");
}

/// A controller script without a `#!` line runs from a shell but not through exec
/// (ENOEXEC): `asv run --controller-bin` and `asv swap --bin` refuse it up front, as bad
/// input naming the file, instead of failing the run.
#[test]
fn a_controller_script_without_a_shebang_is_bad_input() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().expect("temp dir");
    let script = dir.path().join("no-shebang.sh");
    std::fs::write(&script, "exec sleep 1\n").expect("script");
    std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o700)).expect("chmod");
    let s = utf8(&script);
    let why = "not a program: neither an ELF binary nor a script starting with a #! line \
               (add e.g. #!/bin/sh or #!/usr/bin/env python3)";
    let o = asv_within(
        &["run", "config/circular.toml", "--controller-bin", s, "-q"],
        Duration::from_secs(30),
    );
    assert_refused(&o, &format!("--controller-bin {s}: {why}"));
    let o = asv(&["swap", "--bin", s]);
    assert_refused(&o, &format!("--bin {s}: {why}"));
}

/// `asv swap --run <unknown> --bin <missing>`: the missing binary is the caller's own
/// mistake, whatever the run: it is named first.
#[test]
fn asv_swap_checks_its_binary_before_it_looks_for_the_run() {
    let dir = tempfile::tempdir().expect("temp dir");
    let missing = dir.path().join("no-such-controller");
    let m = utf8(&missing);
    let o = asv(&["swap", "--run", "asv_0123456789abcdef_", "--bin", m]);
    assert_refused(
        &o,
        &format!("--bin {m}: No such file or directory (os error 2)"),
    );
}
