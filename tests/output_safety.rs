//! Output folders are safe: no planted symlink is followed, a non-empty `--out` needs
//! `--force` (which removes only a run's files), what we create is 0600/0700, a run that never
//! reaches tick 0 leaves no folder, a full disk is exit 1 with no complete-looking log, and a
//! long run's memory stays bounded because its log streams.

mod support;

use std::fs;
use std::os::unix::fs::{symlink, PermissionsExt};
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, Output, Stdio};

use support::{repo, repo_file, KillOnDrop};

/// `asv simulate config/circular.toml --out OUT -q` plus `extra`.
fn simulate_into(out: &Path, extra: &[&str]) -> Output {
    let out = out.to_str().expect("utf-8 path");
    let mut args = vec!["simulate", "config/circular.toml", "-q", "--out", out];
    args.extend_from_slice(extra);
    support::asv(&args)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Asserts the exit code and the whole of stderr.
fn assert_exit(o: &Output, code: i32, want_stderr: &str) {
    assert_eq!(o.status.code(), Some(code), "{}", stderr(o));
    assert_eq!(stderr(o), want_stderr);
}

fn mode(p: &Path) -> u32 {
    fs::metadata(p).expect("stat").permissions().mode() & 0o777
}

#[test]
fn a_planted_symlink_is_never_followed() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let victim = tmp.path().join("victim.txt");
    fs::write(&victim, "precious").expect("writing the victim");
    let out = tmp.path().join("out");
    fs::create_dir(&out).expect("out folder");
    symlink(&victim, out.join("log.csv")).expect("planting log.csv");
    symlink(&victim, out.join("metrics.json.partial")).expect("planting metrics.json.partial");

    // Non-empty: refused as it is.
    let o = simulate_into(&out, &["--duration", "1"]);
    assert_exit(
        &o,
        2,
        &format!(
            "error: --out: {}: not empty (pass --force to replace the run's files in it)\n",
            out.display()
        ),
    );
    // --force unlinks the planted names and writes fresh files; the target is untouched.
    let o = simulate_into(&out, &["--duration", "1", "--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(fs::read_to_string(&victim).expect("victim"), "precious");
    for f in ["log.csv", "metrics.json"] {
        let meta = fs::symlink_metadata(out.join(f)).expect("written");
        assert!(meta.file_type().is_file(), "{f} is a regular file");
    }
    assert!(!out.join("metrics.json.partial").exists());

    // --out itself a symlink: refused, its target stays empty.
    let real = tmp.path().join("real");
    fs::create_dir(&real).expect("real folder");
    let link = tmp.path().join("link");
    symlink(&real, &link).expect("planting the folder link");
    let o = simulate_into(&link, &["--duration", "1"]);
    let want = format!(
        "error: --out: {}: is a symbolic link; refusing to follow it (name the folder itself)\n",
        link.display()
    );
    assert_exit(&o, 2, &want);
    assert_eq!(fs::read_dir(&real).expect("real").count(), 0);
}

#[test]
fn out_naming_a_file_or_a_path_below_one_is_refused() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let file = tmp.path().join("notes.txt");
    fs::write(&file, "mine").expect("writing a file");
    let o = simulate_into(&file, &["--duration", "1"]);
    assert_exit(
        &o,
        2,
        &format!("error: --out: {}: is a file\n", file.display()),
    );
    let below = file.join("run");
    let o = simulate_into(&below, &["--duration", "1"]);
    assert_exit(
        &o,
        2,
        &format!(
            "error: --out: {}: not a folder (a parent is a file)\n",
            below.display()
        ),
    );
    assert_eq!(fs::read_to_string(&file).expect("file"), "mine");
}

#[test]
fn force_replaces_a_runs_files_and_nothing_else() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("out");
    fs::create_dir_all(out.join("plots")).expect("out/plots");
    fs::write(out.join("timing.json"), "{\"stale\": true}\n").expect("stale timing.json");
    fs::write(out.join("log.csv"), "stale").expect("stale log.csv");
    fs::write(out.join("plots/path.svg"), "<svg/>").expect("stale plot");
    fs::write(out.join("timing.csv"), "stale").expect("stale timing.csv");
    fs::write(out.join("run.json"), "stale").expect("stale run.json");
    fs::create_dir_all(out.join("histograms")).expect("out/histograms");
    fs::write(out.join("histograms/state_to_cmd.hdr"), "stale").expect("stale .hdr");
    let o = simulate_into(&out, &["--duration", "1", "--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut names: Vec<String> = fs::read_dir(&out)
        .expect("out")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        ["log.csv", "metrics.json", "run.json", "scenario.toml"],
        "stale files removed"
    );
    let log = support::read_log(&out.join("log.csv"));
    assert_eq!(log.rows.len(), 100);

    // A file no run writes: --force refuses and deletes nothing.
    fs::write(out.join("notes.txt"), "mine").expect("a foreign file");
    let o = simulate_into(&out, &["--duration", "1", "--force"]);
    let want = format!(
        "error: --out: {}: holds `notes.txt`, which is not a file of a run; refusing to empty it\n",
        out.display()
    );
    assert_exit(&o, 2, &want);
    assert!(out.join("log.csv").is_file() && out.join("notes.txt").is_file());

    // A histograms folder holding anything but .hdr files is not a run's either.
    fs::remove_file(out.join("notes.txt")).expect("removing notes.txt");
    fs::create_dir_all(out.join("histograms")).expect("out/histograms");
    fs::write(out.join("histograms/notes.txt"), "mine").expect("a foreign file");
    let o = simulate_into(&out, &["--duration", "1", "--force"]);
    let want = format!(
        "error: --out: {}: holds `histograms`, which is not a file of a run; refusing to empty it\n",
        out.display()
    );
    assert_exit(&o, 2, &want);
    assert!(out.join("histograms/notes.txt").is_file());
}

#[test]
fn what_a_run_creates_is_private() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("a/b");
    let o = simulate_into(&out, &["--duration", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(mode(&tmp.path().join("a")), 0o700);
    assert_eq!(mode(&out), 0o700);
    for f in ["log.csv", "metrics.json"] {
        assert_eq!(mode(&out.join(f)), 0o600, "{f}");
    }
    // The default folder under runs/, from another working directory.
    let o = support::asv_command()
        .args(["simulate", "-q", "--duration", "1"])
        .arg(repo_file("config/circular.toml"))
        .current_dir(tmp.path())
        .output()
        .expect("asv starts");
    assert!(o.status.success(), "{}", stderr(&o));
    let runs = tmp.path().join("runs");
    assert_eq!(mode(&runs), 0o700);
    let dirs: Vec<_> = fs::read_dir(&runs)
        .expect("runs/")
        .map(|e| e.expect("entry").path())
        .filter(|p| !p.is_symlink())
        .collect();
    assert_eq!(dirs.len(), 1);
    assert_eq!(
        fs::read_link(runs.join("latest")).ok().as_deref(),
        dirs[0].file_name().map(Path::new),
        "runs/latest is a link to the run's folder"
    );
    assert_eq!(mode(&dirs[0]), 0o700);
    assert_eq!(mode(&dirs[0].join("log.csv")), 0o600);
}

/// A bin folder whose loop processes never become ready, so the run stays before tick 0.
fn never_ready_bin_dir(root: &Path) -> std::path::PathBuf {
    let bin = root.join("bin");
    fs::create_dir(&bin).expect("bin folder");
    for name in ["asv-plant", "asv-controller", "asv-reference"] {
        let p = bin.join(name);
        fs::write(&p, "#!/bin/sh\nexec sleep 60\n").expect("writing a stand-in");
        fs::set_permissions(&p, fs::Permissions::from_mode(0o700)).expect("chmod");
    }
    bin
}

#[test]
fn sigint_before_tick_0_leaves_no_folder_and_exits_130() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let bin = never_ready_bin_dir(tmp.path());
    let out = tmp.path().join("run");
    let child = support::asv_command()
        .args(["run", "config/circular.toml", "-q", "--lockstep", "--out"])
        .arg(&out)
        .arg("--bin-dir")
        .arg(&bin)
        .current_dir(repo())
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("asv run starts");
    let sup = child.id();
    let mut guard = KillOnDrop(Some(child), Vec::new());
    // All three stand-ins started: the supervisor waits for them to say ready.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
    loop {
        let kids = support::children_of(sup);
        guard.1 = kids.iter().map(|(p, _)| *p).collect();
        if kids.len() == 3 {
            break;
        }
        assert!(std::time::Instant::now() < deadline, "stand-ins: {kids:?}");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    support::kill(sup, libc::SIGINT);
    let o = guard
        .0
        .take()
        .expect("child present")
        .wait_with_output()
        .expect("asv run ends");
    assert_exit(
        &o,
        130,
        "error: interrupted (SIGINT/SIGTERM) before tick 0; nothing written\n",
    );
    assert!(!out.exists(), "no folder for a run without ticks");
}

/// Runs `cmd` with writes limited to `bytes` per file (EFBIG beyond, SIGXFSZ ignored).
fn with_file_size_limit(cmd: &mut Command, bytes: u64) -> &mut Command {
    // SAFETY: setrlimit and signal are async-signal-safe and touch no memory of the parent.
    unsafe {
        cmd.pre_exec(move || {
            let lim = libc::rlimit {
                rlim_cur: bytes,
                rlim_max: bytes,
            };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            Ok(())
        })
    }
}

#[test]
fn a_full_disk_is_exit_1_and_leaves_no_complete_log() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("run");
    let mut cmd = support::asv_command();
    cmd.args(["simulate", "config/circular.toml", "-q", "--out"])
        .arg(&out)
        .current_dir(repo())
        .env_remove("RUST_LOG");
    let o = with_file_size_limit(&mut cmd, 200_000)
        .output()
        .expect("asv starts");
    let want = format!(
        "error: {}: writing (the partial log is left as log.csv.partial): File too large (os error 27)\n",
        out.join("log.csv").display()
    );
    assert_exit(&o, 1, &want);
    assert!(!out.join("log.csv").exists(), "no complete-looking log");
    assert!(
        !out.join("metrics.json").exists(),
        "no metrics of a partial log"
    );
    let partial = out.join("log.csv.partial");
    assert_eq!(fs::metadata(&partial).expect("partial log").len(), 200_000);

    // `asv report` refuses to draw it as a whole run.
    let o = support::asv(&["report", out.to_str().expect("utf-8")]);
    let text = fs::read_to_string(&partial).expect("partial log");
    let rows = text.matches('\n').count() - 1;
    let want = format!(
        "error: {}: log.csv: partial log of {rows} ticks (the run stopped before finishing it)\n",
        out.display()
    );
    assert_exit(&o, 2, &want);
    assert!(!out.join("plots").exists());
}

/// Peak resident set size of a finished child, KiB (`wait4`'s rusage: this child alone,
/// whatever else the test binary runs in parallel).
fn wait_peak_rss_kib(child: std::process::Child) -> (i32, i64) {
    let mut status = 0;
    // SAFETY: a zeroed rusage is a valid out-parameter.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: waits for our own child; the pointers are valid for the call.
    let pid = unsafe { libc::wait4(child.id() as i32, &mut status, 0, &mut usage) };
    assert_eq!(pid, child.id() as i32, "wait4");
    std::mem::forget(child); // reaped: std must not wait for it again
    assert!(libc::WIFEXITED(status), "status {status:#x}");
    (libc::WEXITSTATUS(status), usage.ru_maxrss)
}

#[test]
fn a_long_simulation_streams_its_log_in_bounded_memory() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("run");
    let child = support::asv_command()
        .args([
            "simulate",
            "config/circular.toml",
            "-q",
            "--controller",
            "pid",
            "--duration",
            "2000",
            "--out",
        ])
        .arg(&out)
        .current_dir(repo())
        .env_remove("RUST_LOG")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("asv starts");
    let (code, peak_kib) = wait_peak_rss_kib(child);
    assert_eq!(code, 0);
    // 200,000 rows held in memory took some 70 MB; streamed, about 14 MB whatever the length.
    assert!(peak_kib < 40 * 1024, "peak RSS {peak_kib} KiB");
    let metrics: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("metrics.json")).expect("metrics"))
            .expect("JSON");
    assert_eq!(metrics["ticks"], 200_000);
    assert_eq!(metrics["complete"], true);
}

/// `asv report` writes its figures like every other output: a symlink planted where a plot
/// goes is replaced, never written through, and the figures are private.
#[test]
fn report_figures_never_write_through_a_planted_symlink() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("run");
    let o = simulate_into(&out, &["--duration", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let victim = tmp.path().join("victim.txt");
    fs::write(&victim, "precious").expect("writing the victim");
    let plots = out.join("plots");
    fs::create_dir(&plots).expect("plots folder");
    symlink(&victim, plots.join("path.svg")).expect("planting path.svg");
    symlink(&victim, plots.join("path.png")).expect("planting path.png");
    let o = support::asv(&["report", out.to_str().expect("utf-8")]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(fs::read_to_string(&victim).expect("victim"), "precious");
    for f in ["path.svg", "path.png"] {
        let meta = fs::symlink_metadata(plots.join(f)).expect("written");
        assert!(meta.file_type().is_file(), "{f} is a regular file now");
        assert_eq!(mode(&plots.join(f)), 0o600, "{f}");
    }
    assert!(
        fs::read_dir(&plots)
            .expect("plots")
            .flatten()
            .all(|e| !e.file_name().to_string_lossy().ends_with(".partial")),
        "no partial file is left"
    );
}

/// `asv compare --out` follows the rule of `run`, `study` and `tune`: a folder that is not
/// empty is refused (exit 2, nothing written), `--force` replaces a compare's own files
/// (its two run folders included), and a folder holding anything else is never emptied.
#[test]
fn compare_refuses_a_non_empty_out_and_force_replaces_only_a_compares_files() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("cmp");
    let out_s = out.to_str().expect("utf-8 path");
    let compare = |extra: &[&str]| {
        let mut args = vec!["compare", "config/circular.toml", "--duration", "1", "-q"];
        args.extend_from_slice(&["--out", out_s]);
        args.extend_from_slice(extra);
        support::asv(&args)
    };
    let first = compare(&[]);
    assert!(first.status.success(), "{}", stderr(&first));
    assert_eq!(String::from_utf8_lossy(&first.stdout).trim(), out_s);
    let before = fs::read(out.join("pid/log.csv")).expect("pid/log.csv");
    let o = compare(&[]);
    assert_exit(
        &o,
        2,
        &format!(
            "error: --out: {}: not empty (pass --force to replace the run's files in it)\n",
            out.display()
        ),
    );
    let o = compare(&["--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        fs::read(out.join("pid/log.csv")).expect("pid/log.csv"),
        before
    );
    assert!(out.join("compare.json").is_file());
    // Something of the user's in a law's folder: --force refuses to empty the folder.
    fs::write(out.join("fuzzy-pid/notes.txt"), "mine").expect("a file of the user's");
    let o = compare(&["--force"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("holds `fuzzy-pid`"), "{}", stderr(&o));
    assert_eq!(
        fs::read_to_string(out.join("fuzzy-pid/notes.txt")).expect("left alone"),
        "mine"
    );
}
