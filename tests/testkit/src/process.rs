//! Starting, watching and killing the loop's processes from a test: the repository's paths,
//! the process binaries, `/proc`, the run's shared-memory files, a guard that kills on
//! failure.
//!
//! Nothing here knows where `asv` is: `CARGO_BIN_EXE_asv` exists only while an integration
//! test of the `asv` package compiles, so those tests pass its path in.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// How long the loop processes of a run may take to start on a busy machine.
const LOOP_START_TIMEOUT: Duration = Duration::from_secs(30);

/// How often a wait looks at `/proc` again.
const PROC_POLL: Duration = Duration::from_millis(20);

/// How often a wait asks `asv status` again (each asking starts a process).
const STATUS_POLL: Duration = Duration::from_millis(50);

/// The variable that makes a run's first controller fail (`crash-at=N`, `hang-at=N`,
/// `nan-at=N`), set on `asv run`: only the tests' build of the controllers reads it.
#[cfg(feature = "test-build")]
pub use asv_node::controller::fault::ENV as FAULT_ENV;

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .expect("tests/testkit/ sits two folders below the repository root")
        .to_path_buf()
}

/// A file of the repository.
pub fn repo_file(rel: &str) -> PathBuf {
    repo().join(rel)
}

/// Builds the process binaries `asv run` starts (`asv-plant`, `asv-controller`,
/// `asv-reference`) beside `asv`, once per test binary, and returns their folder: they are
/// other packages' binaries, which Cargo builds for its own package's tests only. The
/// controller is built with its `fault-injection` feature, which the fault tests use; `extra`
/// names further packages whose binaries the tests start.
pub fn process_binaries(asv: &Path, extra: &[&str]) -> &'static Path {
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    BUILT.get_or_init(|| {
        let dir = asv.parent().expect("asv sits in a profile folder");
        // target/<profile>/asv: `debug` is Cargo's dev profile.
        let profile = match dir.file_name().and_then(|n| n.to_str()) {
            Some("debug") | None => "dev".to_string(),
            Some(other) => other.to_string(),
        };
        let target_dir = dir
            .parent()
            .expect("a profile folder sits in the target folder");
        let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
        let status = Command::new(cargo)
            .current_dir(repo())
            .args(["build", "--quiet", "--profile", &profile])
            // This crate with the features the `asv` tests use: the build then resolves the
            // same features as theirs and builds only the binaries themselves (see its
            // Cargo.toml's `test-build`).
            .args(["-p", "asv-testkit", "--features"])
            .arg("asv-testkit/log,asv-testkit/test-build")
            .args(["-p", "asv-plant-node", "-p", "asv-reference-node"])
            .args(["-p", "asv-controller-node", "--features"])
            .arg("asv-controller-node/fault-injection")
            .args(extra)
            .arg("--target-dir")
            .arg(target_dir)
            .status()
            .expect("cargo starts");
        assert!(status.success(), "building the process binaries failed");
        dir.to_path_buf()
    })
}

/// Runs `command` with `args` from the repository root, without the caller's `RUST_LOG`.
pub fn output(mut command: Command, args: &[&str]) -> Output {
    command
        .args(args)
        .current_dir(repo())
        .env_remove("RUST_LOG")
        .output()
        .expect("the asv binary starts")
}

/// Processes whose parent is `ppid`, with their command lines.
pub fn children_of(ppid: u32) -> Vec<(u32, String)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").expect("/proc").flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        // Field 4 (after the parenthesised name) is the parent pid.
        let Some(rest) = stat.rsplit_once(')').map(|(_, r)| r.to_string()) else {
            continue;
        };
        let parent: u32 = rest
            .split_whitespace()
            .nth(1)
            .and_then(|p| p.parse().ok())
            .unwrap_or(0);
        if parent == ppid {
            let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            out.push((pid, String::from_utf8_lossy(&cmd).replace('\0', " ")));
        }
    }
    out
}

/// Whether `pid` is running (a zombie is not).
pub fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // A zombie is dead; only its entry remains until it is reaped.
        Ok(stat) => !stat
            .rsplit_once(')')
            .is_some_and(|(_, r)| r.trim_start().starts_with('Z')),
        Err(_) => false,
    }
}

/// Every file of the run `prefix` under /dev/shm and this user's iceoryx2 root
/// (`/dev/shm/ix2-<uid>/`), found independently of `asv_ipc::prefix_files`.
pub fn run_files(prefix: &str) -> Vec<String> {
    let mut found = Vec::new();
    let mut stack = vec![
        Path::new("/dev/shm").to_path_buf(),
        asv_ipc::iceoryx2_root(),
    ];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let path = e.path();
            if e.file_name().to_string_lossy().starts_with(prefix) {
                found.push(path.display().to_string());
            }
            if path.is_dir() {
                stack.push(path);
            }
        }
    }
    found
}

/// Kills the supervisor and its children if a test fails half-way.
pub struct KillOnDrop(pub Option<Child>, pub Vec<u32>);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        for pid in &self.1 {
            kill(*pid, libc::SIGKILL);
        }
        if let Some(c) = &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Starts `asv run` (`cmd`) and waits until its loop processes are up; returns the guard
/// that kills them all on failure, and the run's prefix.
pub fn spawn_loop(cmd: &mut Command) -> (KillOnDrop, String) {
    let child = cmd.spawn().expect("asv run starts");
    let sup = child.id();
    let mut guard = KillOnDrop(Some(child), Vec::new());
    let (kids, prefix) = wait_for_loop(sup, 3);
    guard.1 = kids.iter().map(|(p, _)| *p).collect();
    (guard, prefix)
}

/// `timing.json` of a run folder.
pub fn timing(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("timing.json")).expect("timing.json written");
    serde_json::from_str(&text).expect("timing.json is JSON")
}

/// Waits until the supervisor `sup` has `at_least` children (its three loop processes, and
/// any more controllers); returns them and the run's prefix.
pub fn wait_for_loop(sup: u32, at_least: usize) -> (Vec<(u32, String)>, String) {
    let deadline = Instant::now() + LOOP_START_TIMEOUT;
    loop {
        let kids = children_of(sup);
        if kids.len() >= at_least {
            let prefix = kids[0]
                .1
                .split_whitespace()
                .skip_while(|a| *a != "--prefix")
                .nth(1)
                .expect("children get --prefix")
                .to_string();
            return (kids, prefix);
        }
        assert!(
            Instant::now() < deadline,
            "the loop processes did not start: {kids:?}"
        );
        std::thread::sleep(PROC_POLL);
    }
}

/// The pid of the child of `sup` whose command line contains `needle`.
pub fn child_pid(sup: u32, needle: &str) -> Option<u32> {
    children_of(sup)
        .into_iter()
        .find(|(_, c)| c.contains(needle))
        .map(|(p, _)| p)
}

/// Sends `signal` to `pid`.
pub fn kill(pid: u32, signal: i32) {
    // SAFETY: kill has no memory preconditions.
    unsafe { libc::kill(pid as i32, signal) };
}

/// Waits until `asv status` (run by `status`) lists the run `prefix`: it is registered once
/// every process is ready, just before tick 0, so a test that needs a ticking loop does not
/// act on a machine too busy to have started it yet.
pub fn wait_until_listed(mut status: impl FnMut() -> Output, prefix: &str, within: Duration) {
    let deadline = Instant::now() + within;
    loop {
        let o = status();
        if String::from_utf8_lossy(&o.stdout).contains(prefix) {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "run {prefix} was not listed by asv status within {within:?}"
        );
        std::thread::sleep(STATUS_POLL);
    }
}
