//! `scripts/soak`, shortened: a realtime run with swaps and controller SIGKILLs loses no
//! sample, swaps and restarts, samples every process's memory and leaves no file. Deadline
//! misses are not asserted: a realtime run on a loaded machine misses some.

mod support;

use std::os::unix::fs::PermissionsExt;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use support::{repo_file, run_files};

/// Longer than any shortened soak takes, even on a loaded machine: only a hang reaches it.
const HANG_LIMIT: Duration = Duration::from_secs(300);

/// The soak script with its whole process group (the run and its processes): stopped, then
/// killed, if the test fails half-way.
struct Soak(Option<Child>);

impl Drop for Soak {
    fn drop(&mut self) {
        let Some(child) = &mut self.0 else { return };
        let group = child.id();
        // SIGTERM first: the script stops the run, and the run removes its files.
        kill_group(group, libc::SIGTERM);
        let until = Instant::now() + Duration::from_secs(5);
        while Instant::now() < until && matches!(child.try_wait(), Ok(None)) {
            std::thread::sleep(Duration::from_millis(50));
        }
        kill_group(group, libc::SIGKILL);
        let _ = child.wait();
    }
}

fn kill_group(group: u32, signal: i32) {
    let Ok(group) = i32::try_from(group) else {
        return;
    };
    // SAFETY: kill has no memory preconditions; a negative pid addresses the group.
    unsafe { libc::kill(-group, signal) };
}

/// A private folder for the session registry (`XDG_RUNTIME_DIR`), so that the script's
/// `asv status` sees this run only.
fn private_dir() -> tempfile::TempDir {
    let d = tempfile::tempdir().expect("temp dir");
    std::fs::set_permissions(d.path(), std::fs::Permissions::from_mode(0o700)).expect("chmod");
    d
}

/// The value of `key: value` in the summary.
fn field<'a>(summary: &'a str, key: &str) -> &'a str {
    summary
        .lines()
        .find_map(|l| l.strip_prefix(key)?.strip_prefix(": "))
        .unwrap_or_else(|| panic!("summary has no {key}:\n{summary}"))
}

fn count(summary: &str, key: &str) -> u64 {
    let v = field(summary, key);
    v.parse()
        .unwrap_or_else(|_| panic!("{key}: not a count: {v:?}\n{summary}"))
}

fn mode(path: &Path) -> u32 {
    std::fs::symlink_metadata(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .permissions()
        .mode()
        & 0o777
}

#[test]
fn a_short_soak_with_swaps_and_kills_loses_nothing_and_leaves_nothing() {
    support::process_binaries();
    let tmp = tempfile::tempdir().expect("temp dir");
    let registry = private_dir();
    let out = tmp.path().join("soak");
    let child = Command::new(repo_file("scripts/soak"))
        .args([
            "--duration",
            "30",
            "--swap-every",
            "3",
            "--kill-every",
            "10",
        ])
        .args(["--sample-every", "1", "--out"])
        .arg(&out)
        .arg("--asv")
        .arg(env!("CARGO_BIN_EXE_asv"))
        .arg("config/circular.toml")
        .current_dir(repo_file(""))
        .env("XDG_RUNTIME_DIR", registry.path())
        .env_remove("RUST_LOG")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0)
        .spawn()
        .expect("scripts/soak starts");
    let mut soak = Soak(Some(child));
    let deadline = Instant::now() + HANG_LIMIT;
    while soak
        .0
        .as_mut()
        .expect("child")
        .try_wait()
        .expect("wait")
        .is_none()
    {
        assert!(Instant::now() < deadline, "scripts/soak hangs");
        std::thread::sleep(Duration::from_millis(100));
    }
    let o = soak
        .0
        .take()
        .expect("child")
        .wait_with_output()
        .expect("output");
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{stdout}\n{stderr}");

    let summary = std::fs::read_to_string(out.join("summary.txt")).expect("summary.txt");
    assert!(
        stdout.contains(&summary),
        "the summary is printed:\n{stdout}"
    );
    assert_eq!(field(&summary, "verdict"), "ok", "{summary}");
    assert_eq!(count(&summary, "asv_run_exit"), 0, "{summary}");
    assert_eq!(count(&summary, "lost_samples"), 0, "{summary}");
    assert!(count(&summary, "swaps") >= 1, "{summary}");
    assert!(count(&summary, "restarts") >= 1, "{summary}");
    assert!(count(&summary, "controller_kills") >= 1, "{summary}");
    assert_eq!(count(&summary, "files_left"), 0, "{summary}");
    assert!(count(&summary, "ticks") > 0, "{summary}");
    for role in ["plant", "controller", "reference", "supervisor"] {
        assert!(
            field(&summary, &format!("rss_{role}")).contains(" KiB -> "),
            "{summary}"
        );
    }

    let csv = std::fs::read_to_string(out.join("rss.csv")).expect("rss.csv");
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("t_s,role,pid,vmrss_kib,vmhwm_kib"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    for row in &rows {
        assert_eq!(row.len(), 5, "{row:?}");
        for n in [row[0], row[2], row[3], row[4]] {
            n.parse::<u64>()
                .unwrap_or_else(|_| panic!("not a number: {row:?}"));
        }
    }
    for role in ["plant", "controller", "reference", "supervisor"] {
        assert!(rows.iter().any(|r| r[1] == role), "no {role} rows:\n{csv}");
    }

    let prefix = field(&summary, "run");
    assert!(prefix.starts_with("asv_"), "{summary}");
    assert!(run_files(prefix).is_empty(), "{:?}", run_files(prefix));
    assert_eq!(mode(&out), 0o700);
    for f in ["summary.txt", "rss.csv", "events.csv", "run/timing.json"] {
        assert_eq!(mode(&out.join(f)), 0o600, "{f}");
    }
}

#[test]
fn bad_arguments_are_refused_with_the_flag_and_exit_2() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("soak");
    let out = out.to_str().expect("utf-8 temp path");
    for (args, message) in [
        (
            vec!["--out", out, "--duration", "ten", "config/circular.toml"],
            "scripts/soak: --duration: expected a whole number of seconds, got \"ten\"\n",
        ),
        (
            vec!["--out", out, "--kill-every", "0", "config/circular.toml"],
            "scripts/soak: --kill-every: must be 1 to 86400 seconds, got 0\n",
        ),
        (
            vec!["config/circular.toml"],
            "scripts/soak: --out: missing\n",
        ),
        (
            vec!["--out", out, "--frobnicate", "config/circular.toml"],
            "scripts/soak: --frobnicate: unknown option\n",
        ),
    ] {
        let o = Command::new(repo_file("scripts/soak"))
            .args(&args)
            .current_dir(repo_file(""))
            .output()
            .expect("scripts/soak starts");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(
            stderr,
            format!("{message}Try 'scripts/soak --help'.\n"),
            "{args:?}"
        );
        assert!(!Path::new(out).exists(), "{args:?} created {out}");
    }
}
