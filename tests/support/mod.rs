//! The integration tests' helpers: `asv-testkit`, plus what needs the path of this package's
//! `asv` binary (`CARGO_BIN_EXE_asv` exists only while an integration test of it compiles).
// Each test binary uses a part of what is here.
#![allow(dead_code, unused_imports)]

use std::path::Path;
use std::process::{Command, Output};

pub mod hosts;
pub mod restarts;

pub use asv_testkit::log::{read_log, read_timing, Log, Row};
pub use asv_testkit::process::{
    alive, child_pid, children_of, kill, repo, repo_file, run_files, spawn_loop, timing,
    wait_for_loop, KillOnDrop,
};

/// Further packages whose binaries the tests start: the external controller of `examples/`
/// and the Zenoh bridge of `asv run --remote`.
const PROCESS_PACKAGES_EXTRA: &[&str] = &["-p", "asv-fl-controller", "-p", "asv-remote"];

/// The process binaries `asv run` starts and the example controller, built once per test
/// binary beside `asv`; their folder.
pub fn process_binaries() -> &'static Path {
    asv_testkit::process::process_binaries(
        Path::new(env!("CARGO_BIN_EXE_asv")),
        PROCESS_PACKAGES_EXTRA,
    )
}

/// `asv`, with the process binaries it starts built beside it.
pub fn asv_command() -> Command {
    process_binaries();
    Command::new(env!("CARGO_BIN_EXE_asv"))
}

/// Runs the `asv` binary with `args` from the repository root.
pub fn asv(args: &[&str]) -> Output {
    asv_testkit::process::output(asv_command(), args)
}

/// `asv run …` (quiet) from the repository root, stdin closed, stderr captured.
pub fn asv_run(args: &[&str]) -> Command {
    let mut c = asv_command();
    c.arg("run")
        .args(args)
        .arg("-q")
        .current_dir(repo())
        .stdin(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped());
    c
}

/// Makes the first controller of the run `cmd` starts fail as `fault` says (`crash-at=N`,
/// `hang-at=N`, `nan-at=N`); `asv` itself has no flag for it.
pub fn inject<'a>(cmd: &'a mut Command, fault: &str) -> &'a mut Command {
    cmd.env(asv_testkit::process::FAULT_ENV, fault)
}

/// Runs `asv run ARGS --out <temp>` to its end, which must succeed; returns the folder.
pub fn run_to_end(args: &[&str]) -> tempfile::TempDir {
    run_to_end_with(args, None)
}

/// [`run_to_end`], the first controller failing as `fault` says ([`inject`]).
pub fn run_to_end_with(args: &[&str], fault: Option<&str>) -> tempfile::TempDir {
    let out = tempfile::tempdir().expect("temp dir");
    let mut all = args.to_vec();
    all.extend(["--out", out.path().to_str().expect("utf-8 temp path")]);
    let mut cmd = asv_run(&all);
    if let Some(f) = fault {
        inject(&mut cmd, f);
    }
    let o = cmd.output().expect("asv run starts");
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

/// Largest per-tick command change `max_i |τ_k − τ_{k−1}|` over `rows[from..to]`.
pub fn largest_jump(log: &Log, from: usize, to: usize) -> f64 {
    (from.max(1)..to)
        .map(|k| jump_at(log, k))
        .fold(0.0, f64::max)
}

/// The command change at tick `k`, `max_i |τ_k − τ_{k−1}|`.
pub fn jump_at(log: &Log, k: usize) -> f64 {
    let (a, b) = (&log.rows[k - 1], &log.rows[k]);
    ["tau_x", "tau_y", "tau_psi"]
        .iter()
        .map(|c| (b.get(c) - a.get(c)).abs())
        .fold(0.0, f64::max)
}

/// `metrics.json`'s `(position RMSE, heading RMSE)`.
pub fn rmse(out: &Path) -> (f64, f64) {
    let text = std::fs::read_to_string(out.join("metrics.json")).expect("metrics.json");
    let m: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    let get = |axis: &str| m[axis]["rmse"].as_f64().expect("a number");
    (get("position"), get("psi"))
}

/// `asv status` until the run `prefix` shows `label` as its controller.
pub fn wait_for_controller(prefix: &str, label: &str, within: std::time::Duration) -> bool {
    let deadline = std::time::Instant::now() + within;
    while std::time::Instant::now() < deadline {
        let o = asv(&["status", "--json"]);
        let sessions: serde_json::Value =
            serde_json::from_slice(&o.stdout).unwrap_or(serde_json::Value::Null);
        let listed = sessions.as_array().is_some_and(|a| {
            a.iter()
                .any(|s| s["run"] == prefix && s["controller"] == label)
        });
        if listed {
            return true;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    false
}

/// Waits until `asv status` lists the run `prefix` (see the testkit's `wait_until_listed`).
pub fn wait_until_listed(prefix: &str, within: std::time::Duration) {
    asv_testkit::process::wait_until_listed(|| asv(&["status"]), prefix, within)
}

/// Runs `asv ARGS -q --out DIR/run` from the repository root (ARGS split at spaces), which
/// must succeed; returns the folder.
pub fn record_in(dir: &Path, args: &str) -> std::path::PathBuf {
    record_in_with(dir, args, None)
}

/// [`record_in`], the first controller failing as `fault` says ([`inject`]).
pub fn record_in_with(dir: &Path, args: &str, fault: Option<&str>) -> std::path::PathBuf {
    let out = dir.join("run");
    let mut all: Vec<&str> = args.split_whitespace().collect();
    all.extend(["-q", "--out", out.to_str().expect("utf-8 path")]);
    let mut cmd = asv_command();
    if let Some(f) = fault {
        inject(&mut cmd, f);
    }
    let o = cmd
        .args(&all)
        .current_dir(repo())
        .stdin(std::process::Stdio::null())
        .output()
        .expect("asv starts");
    assert!(
        o.status.success(),
        "{args}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

/// A running `asv run` with its processes known and listed by `asv status`: killed with its
/// children if the test fails half-way.
pub struct Running {
    pub guard: KillOnDrop,
    pub sup: u32,
    pub prefix: String,
    pub kids: Vec<(u32, String)>,
}

impl Running {
    pub fn start(args: &[&str]) -> Self {
        Self::spawn(asv_run(args))
    }

    /// `asv run` as `cmd` has it (its stderr piped, so that `finish` returns it).
    pub fn spawn(mut cmd: Command) -> Self {
        let child = cmd.spawn().expect("asv run starts");
        let sup = child.id();
        let mut guard = KillOnDrop(Some(child), Vec::new());
        let (kids, prefix) = wait_for_loop(sup, 3);
        guard.1 = kids.iter().map(|(p, _)| *p).collect();
        wait_until_listed(&prefix, std::time::Duration::from_secs(30));
        Self {
            guard,
            sup,
            prefix,
            kids,
        }
    }

    /// Waits for the end of the run.
    pub fn finish(mut self) -> std::process::Output {
        self.guard
            .0
            .take()
            .expect("child")
            .wait_with_output()
            .expect("run ends")
    }
}

/// A regression that blocks or reads forever must fail the test, not hang it: `asv ARGS` in
/// `cwd` with a time-out, killed when it passes.
pub fn asv_within(args: &[&str], cwd: &Path, limit: std::time::Duration) -> Output {
    asv_within_cmd(asv_command(), args, cwd, limit)
}

/// [`asv_within`] with a command of the caller's (its environment, say).
pub fn asv_within_cmd(
    mut cmd: Command,
    args: &[&str],
    cwd: &Path,
    limit: std::time::Duration,
) -> Output {
    let mut child = cmd
        .args(args)
        .current_dir(cwd)
        .env_remove("RUST_LOG")
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("the asv binary starts");
    let give_up = std::time::Instant::now() + limit;
    loop {
        if child.try_wait().expect("wait for asv").is_some() {
            return child.wait_with_output().expect("asv output");
        }
        if std::time::Instant::now() > give_up {
            let _ = child.kill();
            let _ = child.wait();
            panic!("asv {args:?} did not finish within {limit:?}");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// Makes a FIFO at `path` that nobody will write to: opening it the ordinary way blocks.
pub fn mkfifo(path: &Path) {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(path.as_os_str().as_bytes()).expect("no NUL in the path");
    // SAFETY: `c` is a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0, "mkfifo");
}
