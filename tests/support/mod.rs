//! Helpers shared by the integration tests: paths, running `asv`, reading `log.csv`.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use std::process::{Child, Command, Output};

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("supervisor/ sits in the repository root")
        .to_path_buf()
}

/// A file of the repository.
pub fn repo_file(rel: &str) -> PathBuf {
    repo().join(rel)
}

/// The process binaries `asv run` starts (`asv-plant`, `asv-controller`, `asv-reference`) and
/// the example controller, built once per test binary beside `asv`: they are other packages'
/// binaries, which Cargo builds for its own package's tests only. The controller is built with
/// its `fault-injection` feature, which the fault tests use.
pub fn process_binaries() -> &'static Path {
    static BUILT: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BUILT.get_or_init(|| {
        let asv = Path::new(env!("CARGO_BIN_EXE_asv"));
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
            .args(["-p", "asv-plant-node", "-p", "asv-reference-node"])
            .args(["-p", "asv-controller-node", "--features"])
            .arg("asv-controller-node/fault-injection")
            .args(PROCESS_PACKAGES_EXTRA)
            .arg("--target-dir")
            .arg(target_dir)
            .status()
            .expect("cargo starts");
        assert!(status.success(), "building the process binaries failed");
        dir.to_path_buf()
    })
}

/// Further packages whose binaries the tests start: the external controller of `examples/`.
const PROCESS_PACKAGES_EXTRA: &[&str] = &["-p", "asv-fl-controller"];

/// `asv`, with the process binaries it starts built beside it.
pub fn asv_command() -> Command {
    process_binaries();
    Command::new(env!("CARGO_BIN_EXE_asv"))
}

/// Runs the `asv` binary with `args` from the repository root.
pub fn asv(args: &[&str]) -> Output {
    asv_command()
        .args(args)
        .current_dir(repo())
        .env_remove("RUST_LOG")
        .output()
        .expect("the asv binary starts")
}

/// A parsed `log.csv`: the header line as written and each row, read by the log's own reader
/// (which refuses a wrong header, a short row or a non-finite number, naming line and column).
pub struct Log {
    pub header: String,
    pub rows: Vec<Row>,
}

/// One row of `log.csv`: the reader's row (`tick`, `controller`, `get(Column)`), plus
/// columns by header name for the tests' convenience.
pub struct Row(pub asv::record::LogRow);

impl std::ops::Deref for Row {
    type Target = asv::record::LogRow;

    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl Row {
    /// Float column `name` (`t` … `kd_psi`), resolved through the log's column enum.
    pub fn get(&self, name: &str) -> f64 {
        use asv::record::Column;
        let c = Column::from_name(name).unwrap_or_else(|| panic!("no column {name}"));
        assert!(
            !matches!(c, Column::Tick | Column::Controller),
            "{name} is not a float column"
        );
        self.0.get(c)
    }

    /// Three columns as an array.
    pub fn get3(&self, names: [&str; 3]) -> [f64; 3] {
        names.map(|n| self.get(n))
    }
}

/// Reads and parses a log file; panics naming the file, line and column of any fault.
pub fn read_log(path: &Path) -> Log {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = text.lines().next().expect("log has a header").to_string();
    let rows = asv::record::LogReader::new(text.as_bytes())
        .map(|r| Row(r.unwrap_or_else(|e| panic!("{}: {e}", path.display()))))
        .collect();
    Log { header, rows }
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
/// (`/tmp/iceoryx2-<uid>/`), found independently of `asv_ipc::prefix_files`.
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
            // SAFETY: kill has no memory preconditions.
            unsafe { libc::kill(*pid as i32, libc::SIGKILL) };
        }
        if let Some(c) = &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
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

/// Starts `asv run` (`cmd`, e.g. from [`asv_run`]) and waits until its loop processes are
/// up; returns the guard that kills them all on failure, and the run's prefix.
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

/// Waits until the supervisor `sup` has its three loop processes (and `extra` more
/// controllers); returns them and the run's prefix.
pub fn wait_for_loop(sup: u32, at_least: usize) -> (Vec<(u32, String)>, String) {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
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
            std::time::Instant::now() < deadline,
            "the loop processes did not start: {kids:?}"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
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

/// Waits until `asv status` lists the run `prefix`: it is registered once every process is
/// ready, just before tick 0, so a test that needs a ticking loop does not act on a machine
/// too busy to have started it yet.
pub fn wait_until_listed(prefix: &str, within: std::time::Duration) {
    let deadline = std::time::Instant::now() + within;
    loop {
        let o = asv(&["status"]);
        if String::from_utf8_lossy(&o.stdout).contains(prefix) {
            return;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "run {prefix} was not listed by asv status within {within:?}"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}
