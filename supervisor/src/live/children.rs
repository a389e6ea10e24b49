//! The supervisor's child processes: started, watched, reaped (with their peak memory) and
//! stopped — SIGTERM first, SIGKILL as the last resort — even when the supervisor fails.
//!
//! Each child leads its own process group, which is what is signalled and what is ended
//! when the child is reaped, so nothing a child started outlives it. A child dies with the
//! supervisor (`PR_SET_PDEATHSIG`), and its group with it ([`crate::live::reaper`]).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

/// Which loop process a child is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// `asv-plant`.
    Plant,
    /// `asv-controller` (one per epoch).
    Controller,
    /// `asv-reference`.
    Reference,
    /// `asv-bridge vessel` (`asv run --remote`): the run's services over Zenoh.
    Bridge,
}

impl Role {
    /// Its log in the run folder's `logs/` (asv_run_folder::logs).
    pub fn log_name(self) -> &'static str {
        match self {
            Role::Plant => "plant",
            Role::Controller => "controller",
            Role::Reference => "reference",
            Role::Bridge => "bridge",
        }
    }

    /// The prefix of its lines: `[plant] `, `[controller#2] `.
    pub fn prefix(self, epoch: u32) -> String {
        match self {
            Role::Controller => format!("[controller#{epoch}] "),
            _ => format!("[{}] ", self.log_name()),
        }
    }

    /// The binary's name.
    pub fn binary(self) -> &'static str {
        match self {
            Role::Plant => "asv-plant",
            Role::Controller => "asv-controller",
            Role::Reference => "asv-reference",
            Role::Bridge => "asv-bridge",
        }
    }

    /// The name used in `timing.json`.
    pub fn name(self) -> &'static str {
        match self {
            Role::Plant => "plant",
            Role::Controller => "controller",
            Role::Reference => "reference",
            Role::Bridge => "bridge",
        }
    }
}

/// How a child ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// Exited with this code.
    Code(i32),
    /// Killed by this signal.
    Signal(i32),
}

impl std::fmt::Display for Exit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Exit::Code(c) => write!(f, "exit code {c}"),
            Exit::Signal(s) => write!(f, "signal {s}"),
        }
    }
}

/// One started child.
#[derive(Debug)]
pub struct Child {
    /// Its role.
    pub role: Role,
    /// Controller epoch (0 for plant and reference).
    pub epoch: u32,
    /// OS process id.
    pub pid: i32,
    /// How it ended, once reaped.
    pub exit: Option<Exit>,
    /// Peak resident set size in KiB (from `wait4`'s rusage once reaped, `/proc` before).
    pub max_rss_kib: u64,
    /// Involuntary context switches so far (likewise: exact once reaped).
    pub involuntary_switches: u64,
    /// User plus system CPU time so far, ns (likewise).
    pub cpu_ns: u64,
    /// Its scheduling policy, as last seen while it ran.
    pub scheduling: Option<asv_run_folder::run_json::Scheduling>,
}

impl Child {
    /// Reaps the child if it has exited (non-blocking); returns how it ended. Before the
    /// reap, while its pid still names its process group, whatever the child left in the
    /// group (a script's `sleep 300 &`) is killed: a child's own children never outlive it.
    pub fn poll(&mut self) -> Option<Exit> {
        if self.exit.is_some() {
            return self.exit;
        }
        if !exited_unreaped(self.pid) {
            return None;
        }
        // SAFETY: kill has no memory preconditions; the group is our child's (its leader is
        // an unreaped zombie, so the id cannot have been reused).
        unsafe { libc::kill(-self.pid, libc::SIGKILL) };
        crate::live::reaper::forget(self.pid);
        let mut status = 0;
        // SAFETY: rusage is plain data; wait4 writes it only on success.
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        // SAFETY: valid pointers; the child has exited, so this returns at once.
        let r = unsafe { libc::wait4(self.pid, &mut status, 0, &mut usage) };
        if r == self.pid {
            self.max_rss_kib = self.max_rss_kib.max(usage.ru_maxrss as u64);
            self.involuntary_switches = self.involuntary_switches.max(usage.ru_nivcsw as u64);
            self.cpu_ns = self.cpu_ns.max(crate::host::rusage_cpu_ns(&usage));
            self.exit = Some(if libc::WIFEXITED(status) {
                Exit::Code(libc::WEXITSTATUS(status))
            } else {
                Exit::Signal(libc::WTERMSIG(status))
            });
        }
        self.exit
    }

    /// Whether it is still running.
    pub fn running(&mut self) -> bool {
        self.poll().is_none()
    }

    /// Samples its peak resident size, its involuntary context switches and its CPU time
    /// from `/proc` while it runs.
    pub fn sample_memory(&mut self) {
        if let Some(kib) = peak_rss_kib(self.pid) {
            self.max_rss_kib = self.max_rss_kib.max(kib);
        }
        if let Some(n) = crate::host::involuntary_switches(self.pid) {
            self.involuntary_switches = self.involuntary_switches.max(n);
        }
        if let Some(ns) = crate::host::cpu_ns(self.pid) {
            self.cpu_ns = self.cpu_ns.max(ns);
        }
        if self.exit.is_none() {
            if let Some(s) = crate::host::scheduling_of(self.pid) {
                self.scheduling = Some(s);
            }
        }
    }

    /// Sends `signal` to its whole process group if it is still running.
    pub fn signal(&mut self, signal: i32) {
        if self.running() {
            // SAFETY: kill has no memory preconditions; the pid is our unreaped child's, the
            // leader of its own group.
            unsafe {
                libc::kill(-self.pid, signal);
            }
        }
    }

    /// SIGKILLs its group and reaps it (the kernel takes a moment, bounded here).
    pub fn kill(&mut self) {
        self.signal(libc::SIGKILL);
        wait_exit(self, Duration::from_secs(2));
    }

    /// Waits up to `grace` for it to exit by itself, then SIGTERM, then SIGKILL.
    pub fn stop(&mut self, grace: Duration) {
        if !wait_exit(self, grace) {
            self.signal(libc::SIGTERM);
            if !wait_exit(self, Duration::from_millis(500)) {
                self.signal(libc::SIGKILL);
                wait_exit(self, Duration::from_secs(5));
            }
        }
    }
}

/// Whether `pid` (our child) has exited, without reaping it (`WNOWAIT`).
fn exited_unreaped(pid: i32) -> bool {
    // SAFETY: siginfo_t is plain data; waitid writes it only on success.
    let mut info: libc::siginfo_t = unsafe { std::mem::zeroed() };
    // SAFETY: valid pointer; WNOHANG never blocks, WNOWAIT leaves the child waitable.
    let r = unsafe {
        libc::waitid(
            libc::P_PID,
            pid as libc::id_t,
            &mut info,
            libc::WEXITED | libc::WNOHANG | libc::WNOWAIT,
        )
    };
    // SAFETY: si_pid is set (to 0 if nothing has exited) whenever waitid succeeds.
    r == 0 && unsafe { info.si_pid() } == pid
}

fn wait_exit(c: &mut Child, within: Duration) -> bool {
    let end = Instant::now() + within;
    loop {
        if c.poll().is_some() {
            return true;
        }
        if Instant::now() >= end {
            return false;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// `VmHWM` of a process in KiB.
pub fn peak_rss_kib(pid: i32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

/// Where the loop binaries are: beside the running `asv`.
pub fn default_bin_dir() -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the asv binary")?;
    Ok(exe
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(".")))
}

/// How to start a loop process: its own binary in the bin folder (beside `asv`), else `asv`
/// itself under the process's name (`asv` is a multi-call binary: `src/main.rs`), which is
/// what an `asv` installed alone (`cargo install --path supervisor`) has.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Program {
    /// The file to execute.
    pub path: PathBuf,
    /// `argv[0]`, when it is not the path (`asv` run as `asv-plant`).
    pub arg0: Option<std::ffi::OsString>,
}

impl Program {
    /// `bin_dir/name` if it is a file, else this `asv` as `name`.
    pub fn find(bin_dir: &Path, name: &str) -> Result<Self> {
        let own = bin_dir.join(name);
        if own.is_file() {
            return Ok(Self {
                path: own,
                arg0: None,
            });
        }
        Ok(Self {
            path: std::env::current_exe().context("locating the asv binary")?,
            arg0: Some(name.into()),
        })
    }

    /// The binary at `path`, as itself (a user's controller).
    pub fn at(path: &Path) -> Self {
        Self {
            path: path.to_path_buf(),
            arg0: None,
        }
    }

    /// A command that runs it.
    pub fn command(&self) -> Command {
        use std::os::unix::process::CommandExt;
        let mut c = Command::new(&self.path);
        if let Some(name) = &self.arg0 {
            c.arg0(name);
        }
        c
    }
}

/// Starts the process of `role` from `bin_dir` ([`Program::find`]) with `args`; stdout is
/// discarded, stderr forwarded line by line ([`crate::live::console`]).
pub fn spawn(bin_dir: &Path, role: Role, epoch: u32, args: &[String]) -> Result<Child> {
    spawn_program(&Program::find(bin_dir, role.binary())?, role, epoch, args)
}

/// Starts the binary at `path` in `role` (e.g. another controller binary for a swap).
pub fn spawn_binary(path: &Path, role: Role, epoch: u32, args: &[String]) -> Result<Child> {
    spawn_program(&Program::at(path), role, epoch, args)
}

/// Starts `program` in `role` with `args` (see [`spawn`]).
pub fn spawn_program(program: &Program, role: Role, epoch: u32, args: &[String]) -> Result<Child> {
    start(program, role, epoch, args, Stdio::null()).map(|(c, _)| c)
}

/// Starts `program` as [`spawn_program`] does, with its stdout a pipe to read (`asv join`
/// waits for the bridge's `ready` and `final` lines).
pub fn spawn_program_piped(
    program: &Program,
    role: Role,
    epoch: u32,
    args: &[String],
) -> Result<(Child, std::process::ChildStdout)> {
    let (child, stdout) = start(program, role, epoch, args, Stdio::piped())?;
    let stdout = stdout.ok_or_else(|| anyhow::anyhow!("no stdout pipe"))?;
    Ok((child, stdout))
}

fn start(
    program: &Program,
    role: Role,
    epoch: u32,
    args: &[String],
    stdout: Stdio,
) -> Result<(Child, Option<std::process::ChildStdout>)> {
    use std::os::unix::process::CommandExt;
    let path = program.path.clone();
    let mut command = program.command();
    command
        .args(args)
        .stdin(Stdio::null())
        .stdout(stdout)
        // Read by a thread of ours, line by line: printed whole above the progress bar
        // behind the child's prefix, and kept in the run's logs/ (live::console).
        .stderr(Stdio::piped())
        // Its own group: a terminal's Ctrl-C or hang-up reaches the supervisor alone, which
        // stops the run in order, and the group can be ended whole.
        .process_group(0);
    let parent = std::process::id() as i32;
    // SAFETY: between fork and exec only async-signal-safe calls (prctl, getppid, _exit).
    unsafe {
        command.pre_exec(move || {
            // Ends with the supervisor's thread that started it (the supervision loop's):
            // SIGTERM, so our processes leave their files clean; the reaper SIGKILLs the
            // group shortly after.
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            if libc::getppid() != parent {
                libc::_exit(1); // the supervisor died before the prctl
            }
            Ok(())
        });
    }
    let mut child = command
        .spawn()
        .with_context(|| format!("starting {}", path.display()))?;
    let pid = child.id() as i32;
    crate::live::reaper::watch(pid);
    let out = child.stdout.take();
    if let Some(err) = child.stderr.take() {
        crate::live::console::forward(err, role.log_name(), role.prefix(epoch));
    }
    let child = Child {
        role,
        epoch,
        pid,
        exit: None,
        max_rss_kib: 0,
        involuntary_switches: 0,
        cpu_ns: 0,
        scheduling: None,
    };
    Ok((child, out))
}
