//! A run folder the offline commands read (`asv replay`, `asv export`, `asv report`) is input:
//! a file in it that is not a regular file, or a log that is not what a run writes, is refused
//! with exit 2 naming the file, never waited on; so is an `--out` that names a file.

mod support;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Output;
use std::time::Duration;

use support::{asv_within, mkfifo, record_in, repo};

/// Long enough for a loaded machine, short enough that a blocked reader fails the test.
const LIMIT: Duration = Duration::from_secs(20);

fn utf8(p: &Path) -> &str {
    p.to_str().expect("utf-8 temp path")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Asserts exit 2 and one `error:` line that contains every piece of `says`.
fn assert_bad_input(o: &Output, says: &[&str]) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.starts_with("error: ") && e.lines().count() == 1, "{e}");
    for s in says {
        assert!(e.contains(s), "`{s}` not in: {e}");
    }
}

/// A short simulated run folder in `tmp`.
fn a_run(tmp: &Path) -> PathBuf {
    record_in(tmp, "simulate config/circular.toml --duration 1")
}

/// `asv replay DIR`, `asv export DIR --mcap` and `asv report DIR`, each into a fresh output.
fn readers(dir: &Path, tmp: &Path, n: usize) -> [Vec<String>; 3] {
    let d = utf8(dir).to_string();
    let out = |what: &str| utf8(&tmp.join(format!("{what}-{n}"))).to_string();
    [
        vec![
            "replay".into(),
            d.clone(),
            "-q".into(),
            "--out".into(),
            out("replay"),
        ],
        vec![
            "export".into(),
            d.clone(),
            "--mcap".into(),
            "--out".into(),
            out("x.mcap"),
        ],
        vec!["report".into(), d, "--out".into(), out("plots")],
    ]
}

fn run(args: &[String]) -> Output {
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    asv_within(&args, &repo(), LIMIT)
}

#[test]
fn a_fifo_or_a_link_in_a_run_folder_is_refused_without_blocking() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = a_run(tmp.path());
    let log = dir.join("log.csv");
    let kept = tmp.path().join("kept.csv");
    fs::rename(&log, &kept).expect("moving log.csv aside");
    mkfifo(&log);
    for args in readers(&dir, tmp.path(), 1) {
        let o = run(&args);
        assert_bad_input(&o, &["log.csv: ", "not a regular file (a named pipe)"]);
    }
    fs::remove_file(&log).expect("removing the FIFO");
    std::os::unix::fs::symlink(&kept, &log).expect("symlink");
    for args in readers(&dir, tmp.path(), 2) {
        let o = run(&args);
        assert_bad_input(&o, &["log.csv: ", "a symbolic link, not followed"]);
    }
    // The optional timing.csv (absent from a simulated run) is opened the same way, by every
    // reader (the replay too, for the ticks the plant skipped).
    fs::remove_file(&log).expect("removing the link");
    fs::rename(&kept, &log).expect("log.csv back");
    mkfifo(&dir.join("timing.csv"));
    for args in &readers(&dir, tmp.path(), 3) {
        let o = run(args);
        assert_bad_input(&o, &["timing.csv: ", "not a regular file (a named pipe)"]);
    }
}

/// `dir`'s log.csv rewritten by `edit` (its text to the new text).
fn spoil(dir: &Path, edit: impl Fn(&str) -> String) {
    let log = dir.join("log.csv");
    let text = fs::read_to_string(&log).expect("log.csv");
    fs::write(&log, edit(&text)).expect("rewriting log.csv");
}

#[test]
fn a_replay_of_a_log_that_is_not_a_runs_is_refused_naming_the_line() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let run = a_run(tmp.path());
    let rows = fs::read_to_string(run.join("log.csv"))
        .expect("log")
        .lines()
        .count();
    type Edit = fn(&str) -> String;
    let cases: [(&str, Edit, String); 3] = [
        (
            "truncated",
            |t| t[..t.len() - 20].to_string(),
            format!("line {rows}: expected 27 fields, got "),
        ),
        (
            "long",
            |t| {
                let three: Vec<&str> = t.lines().take(3).collect();
                format!("{}\n{}\n", three.join("\n"), "7".repeat(10 << 20))
            },
            "line 4: longer than 4096 bytes".into(),
        ),
        (
            "no-controller",
            |t| {
                t.lines()
                    .map(|l| l.rsplit_once(',').expect("a comma").0.to_string() + "\n")
                    .collect()
            },
            "line 1: not a log.csv header: 26 columns, expected 27 (no `controller` column)".into(),
        ),
    ];
    for (name, edit, says) in cases {
        let dir = tmp.path().join(name);
        fs::create_dir(&dir).expect("mkdir");
        for f in ["log.csv", "scenario.toml", "run.json"] {
            fs::copy(run.join(f), dir.join(f)).expect("copying the run");
        }
        spoil(&dir, edit);
        let out = tmp.path().join(format!("out-{name}"));
        let o = run_args(&["replay", utf8(&dir), "-q", "--out", utf8(&out)]);
        assert_bad_input(&o, &[&format!("{}: {says}", dir.join("log.csv").display())]);
    }
}

fn run_args(args: &[&str]) -> Output {
    asv_within(args, &repo(), LIMIT)
}

#[test]
fn report_and_compare_refuse_an_out_that_is_a_file() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let run = a_run(tmp.path());
    let file = tmp.path().join("file");
    fs::write(&file, "mine\n").expect("a file");
    let under = file.join("sub");
    let says = [
        (&file, format!("--out: {}: is a file", file.display())),
        (
            &under,
            format!(
                "--out: {}: not a folder (a parent is a file)",
                under.display()
            ),
        ),
    ];
    for (out, message) in &says {
        let report = run_args(&["report", utf8(&run), "--out", utf8(out)]);
        assert_bad_input(&report, &[message]);
        let compare = [
            "compare",
            "config/circular.toml",
            "--duration",
            "1",
            "--out",
            utf8(out),
        ];
        assert_bad_input(&run_args(&compare), &[message]);
    }
    assert_eq!(
        fs::read_to_string(&file).expect("the file"),
        "mine\n",
        "left alone"
    );
}
