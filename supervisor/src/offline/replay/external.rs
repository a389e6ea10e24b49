//! A controller binary in replay mode ([`asv_node::replay`]) as a [`Controller`], under
//! deadlines: a binary that never says hello, stops answering, answers what it was not asked
//! or never exits cannot hang `asv replay`. It runs in a process group of its own, killed whole
//! on any miss, and the last lines of its stderr are kept (bounded) to say why it failed.

use std::collections::VecDeque;
use std::io::{self, Read, Write};
use std::os::fd::{AsRawFd, RawFd};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStderr, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use asv_controller::{ControlInput, Controller};
use asv_node::replay::{HELLO_MAGIC, REPLY_BYTES};

use super::error::ReplayError;

/// How long the binary has to write its hello once started (it loads the scenario first).
pub const HELLO_WITHIN: Duration = Duration::from_secs(5);
/// How long it has to answer each frame.
pub const REPLY_WITHIN: Duration = Duration::from_secs(2);
/// How long it has to exit once its input is closed.
pub const EXIT_WITHIN: Duration = Duration::from_secs(5);
/// The stderr kept to explain a failure: its last lines, at most this many…
const STDERR_LINES: usize = 20;
/// …within its last bytes.
const STDERR_BYTES: usize = 4096;

/// The last [`STDERR_BYTES`] of the binary's stderr, read by a thread of its own until the
/// pipe closes (when the process group is gone).
struct StderrTail {
    bytes: Arc<Mutex<VecDeque<u8>>>,
    reader: std::thread::JoinHandle<()>,
}

impl StderrTail {
    fn capture(mut stderr: ChildStderr) -> Self {
        let bytes = Arc::new(Mutex::new(VecDeque::with_capacity(STDERR_BYTES)));
        let ring = Arc::clone(&bytes);
        let reader = std::thread::spawn(move || {
            let mut buf = [0u8; 1024];
            while let Ok(n @ 1..) = stderr.read(&mut buf) {
                let mut ring = ring.lock().unwrap_or_else(|p| p.into_inner());
                ring.extend(&buf[..n]);
                let excess = ring.len().saturating_sub(STDERR_BYTES);
                ring.drain(..excess);
            }
        });
        Self { bytes, reader }
    }

    /// Its last lines, each on a line of its own after `  | `, or a note that there were none;
    /// waits briefly for what a killed group wrote last.
    fn last_lines(&self) -> String {
        let until = Instant::now() + Duration::from_millis(500);
        while !self.reader.is_finished() && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(10));
        }
        let ring = self.bytes.lock().unwrap_or_else(|p| p.into_inner());
        let bytes: Vec<u8> = ring.iter().copied().collect();
        let text = String::from_utf8_lossy(&bytes);
        let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
        match lines.len() {
            0 => "; it wrote nothing on stderr".into(),
            n => {
                let shown = &lines[n.saturating_sub(STDERR_LINES)..];
                format!("; its stderr ended with:\n  | {}", shown.join("\n  | "))
            }
        }
    }
}

/// Why a read or write of the pipes did not complete.
enum Miss {
    /// The deadline passed.
    Late,
    /// The binary closed its end (or exited).
    Closed,
    /// The pipe failed.
    Io(io::Error),
}

/// Waits until `fd` is ready for `events` (poll(2)), at most until `deadline`.
fn ready(fd: RawFd, events: libc::c_short, deadline: Instant) -> Result<(), Miss> {
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err(Miss::Late);
        }
        let ms = libc::c_int::try_from(left.as_millis() + 1).unwrap_or(libc::c_int::MAX);
        let mut p = libc::pollfd {
            fd,
            events,
            revents: 0,
        };
        // SAFETY: one valid pollfd, for a file descriptor this process owns.
        match unsafe { libc::poll(&mut p, 1, ms) } {
            0 => continue,
            n if n > 0 => return Ok(()),
            _ => match io::Error::last_os_error() {
                e if e.kind() == io::ErrorKind::Interrupted => continue,
                e => return Err(Miss::Io(e)),
            },
        }
    }
}

/// Makes our end of a pipe non-blocking: every wait on it is a [`ready`] with a deadline.
fn set_nonblocking(fd: &impl AsRawFd) -> io::Result<()> {
    let fd = fd.as_raw_fd();
    // SAFETY: fcntl on a file descriptor this process owns; no memory is passed.
    let flags = unsafe { libc::fcntl(fd, libc::F_GETFL) };
    // SAFETY: as above.
    if flags < 0 || unsafe { libc::fcntl(fd, libc::F_SETFL, flags | libc::O_NONBLOCK) } < 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

/// Moves `len` bytes through `op` (a read or write from the offset it is given), waiting for
/// `events` on `fd` before each, by `deadline`.
fn pump(
    fd: RawFd,
    events: libc::c_short,
    len: usize,
    deadline: Instant,
    mut op: impl FnMut(usize) -> io::Result<usize>,
) -> Result<(), Miss> {
    let mut done = 0;
    while done < len {
        ready(fd, events, deadline)?;
        match op(done) {
            Ok(0) => return Err(Miss::Closed),
            Ok(n) => done += n,
            Err(e) if e.kind() == io::ErrorKind::BrokenPipe => return Err(Miss::Closed),
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted
                ) => {}
            Err(e) => return Err(Miss::Io(e)),
        }
    }
    Ok(())
}

/// Reads exactly `buf.len()` bytes by `deadline`.
fn read_exact_by(src: &mut ChildStdout, buf: &mut [u8], deadline: Instant) -> Result<(), Miss> {
    let (fd, len) = (src.as_raw_fd(), buf.len());
    pump(fd, libc::POLLIN, len, deadline, |at| {
        src.read(&mut buf[at..])
    })
}

/// Writes all of `bytes` by `deadline`.
fn write_all_by(dst: &mut ChildStdin, bytes: &[u8], deadline: Instant) -> Result<(), Miss> {
    let fd = dst.as_raw_fd();
    pump(fd, libc::POLLOUT, bytes.len(), deadline, |at| {
        dst.write(&bytes[at..])
    })
}

/// Whether the binary has written bytes nobody asked for (a reply before its frame).
fn unasked(src: &mut ChildStdout) -> bool {
    let mut p = libc::pollfd {
        fd: src.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one valid pollfd; a zero timeout only looks.
    let n = unsafe { libc::poll(&mut p, 1, 0) };
    if n <= 0 || p.revents & libc::POLLIN == 0 {
        return false;
    }
    // Readable may be the end of the file: only a byte is a byte too many.
    let mut b = [0u8; 1];
    matches!(src.read(&mut b), Ok(1))
}

fn secs(d: Duration) -> String {
    format!("{} s", d.as_secs_f64())
}

/// A controller binary in replay mode: each step is a frame to its stdin and a reply from
/// its stdout, each within its deadline.
pub struct ExternalLaw {
    child: Child,
    stdin: Option<ChildStdin>,
    stdout: ChildStdout,
    stderr: StderrTail,
    bin: PathBuf,
    name: String,
    /// Whether the process group is gone (killed, or exited and swept).
    reaped: bool,
    /// Its exit status, once reaped.
    status: Option<std::process::ExitStatus>,
    /// The first failure; later steps answer NaN, and [`ExternalLaw::finish`] reports it.
    failure: Option<String>,
}

impl ExternalLaw {
    /// Starts `bin` with the replay arguments in a process group of its own and reads its
    /// hello within [`HELLO_WITHIN`]. A binary that ends or writes something else first does
    /// not speak the protocol (bad input); one that says nothing in time failed.
    pub fn start(bin: &Path, scenario: &Path) -> Result<Self, ReplayError> {
        let mut child = Command::new(bin)
            .args(["--replay", "--lockstep", "--prefix", "replay", "--scenario"])
            .arg(scenario)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .process_group(0)
            .spawn()
            .map_err(|e| {
                ReplayError::Io(format!("--controller-bin {}: starting: {e}", bin.display()))
            })?;
        let (stdin, stdout, stderr) =
            (child.stdin.take(), child.stdout.take(), child.stderr.take());
        let (Some(stdin), Some(stdout), Some(stderr)) = (stdin, stdout, stderr) else {
            unreachable!("the three are piped");
        };
        let mut law = Self {
            child,
            stdin: Some(stdin),
            stdout,
            stderr: StderrTail::capture(stderr),
            bin: bin.to_path_buf(),
            name: String::new(),
            reaped: false,
            status: None,
            failure: None,
        };
        let nonblocking = set_nonblocking(&law.stdout).and_then(|()| match &law.stdin {
            Some(s) => set_nonblocking(s),
            None => Ok(()),
        });
        if let Err(e) = nonblocking {
            return Err(law.fail(format!("its pipes: {e}")));
        }
        law.name = law.hello()?;
        Ok(law)
    }

    /// Reads the hello: [`HELLO_MAGIC`], a length byte and the name.
    fn hello(&mut self) -> Result<String, ReplayError> {
        let deadline = Instant::now() + HELLO_WITHIN;
        let mut hello = [0u8; 9];
        let read =
            |buf: &mut [u8], law: &mut Self| match read_exact_by(&mut law.stdout, buf, deadline) {
                Ok(()) => Ok(()),
                Err(Miss::Late) => {
                    Err(law.fail(format!("did not say hello within {}", secs(HELLO_WITHIN))))
                }
                Err(Miss::Io(e)) => Err(law.fail(format!("reading its hello: {e}"))),
                Err(Miss::Closed) => Err(law.not_the_protocol("it closed its output")),
            };
        read(&mut hello, self)?;
        if hello[..8] != HELLO_MAGIC || !(1..=32).contains(&hello[8]) {
            return Err(self.not_the_protocol("it wrote something else"));
        }
        let mut name = vec![0u8; usize::from(hello[8])];
        read(&mut name, self)?;
        String::from_utf8(name).map_err(|_| self.not_the_protocol("its name is not UTF-8"))
    }

    /// A binary that does not speak the replay protocol: bad input, as before deadlines.
    fn not_the_protocol(&mut self, what: &str) -> ReplayError {
        self.kill_group();
        let status = self.status.map(|s| format!(" ({s})")).unwrap_or_default();
        ReplayError::Unsupported(format!(
            "--controller-bin {}: no replay hello: {what}; it does not speak the replay protocol (is it built on asv-node?){status}{}",
            self.bin.display(),
            self.stderr.last_lines()
        ))
    }

    /// Kills the group and says what the binary failed to do, with its last stderr lines.
    fn fail(&mut self, what: String) -> ReplayError {
        self.kill_group();
        ReplayError::Io(self.explain(&what))
    }

    fn explain(&self, what: &str) -> String {
        format!(
            "--controller-bin {}: {what}{}",
            self.bin.display(),
            self.stderr.last_lines()
        )
    }

    /// SIGKILL to the binary's whole process group (what it started too), then reaps it.
    fn kill_group(&mut self) {
        if self.reaped {
            return;
        }
        self.stdin = None;
        // SAFETY: signals the group this child leads (`process_group(0)`); its pid is still
        // ours, not reused, since the child is not reaped yet.
        unsafe { libc::killpg(self.child.id() as libc::pid_t, libc::SIGKILL) };
        self.status = self.child.wait().ok();
        self.reaped = true;
    }

    /// One frame out, one reply in, each within [`REPLY_WITHIN`].
    fn exchange(&mut self, input: &ControlInput) -> Result<([f64; 3], [f64; 9]), String> {
        let deadline = Instant::now() + REPLY_WITHIN;
        let late = || format!("did not reply within {}", secs(REPLY_WITHIN));
        if unasked(&mut self.stdout) {
            return Err(
                "wrote output it was not asked for (more than one reply to a frame)".into(),
            );
        }
        let stdin = self.stdin.as_mut().ok_or("its input is closed")?;
        match write_all_by(stdin, &asv_node::replay::encode_input(input), deadline) {
            Ok(()) => {}
            Err(Miss::Late) => {
                return Err(format!(
                    "did not read its input within {}",
                    secs(REPLY_WITHIN)
                ))
            }
            Err(Miss::Closed) => return Err("closed its input before the end".into()),
            Err(Miss::Io(e)) => return Err(format!("writing its input: {e}")),
        }
        let mut reply = [0u8; REPLY_BYTES];
        match read_exact_by(&mut self.stdout, &mut reply, deadline) {
            Ok(()) => Ok(asv_node::replay::decode_reply(&reply)),
            Err(Miss::Late) => Err(late()),
            Err(Miss::Closed) => Err("ended without replying".into()),
            Err(Miss::Io(e)) => Err(format!("reading its reply: {e}")),
        }
    }

    /// Closes its input and waits [`EXIT_WITHIN`] for it to exit 0; then sweeps its group.
    pub fn finish(mut self) -> Result<(), ReplayError> {
        if let Some(f) = self.failure.take() {
            return Err(ReplayError::Io(self.explain(&f)));
        }
        self.stdin = None;
        let deadline = Instant::now() + EXIT_WITHIN;
        loop {
            match self.exited() {
                Ok(true) => break,
                Ok(false) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(10))
                }
                Ok(false) => {
                    let what = format!(
                        "did not exit within {} after the end of its input",
                        secs(EXIT_WITHIN)
                    );
                    return Err(self.fail(what));
                }
                Err(e) => return Err(self.fail(format!("waiting for it: {e}"))),
            }
        }
        // Exited but not reaped, so its group id is still its own: what it left running goes
        // with it.
        self.kill_group();
        match self.status {
            Some(s) if s.success() => Ok(()),
            Some(s) => Err(ReplayError::Io(self.explain(&format!("ended with {s}")))),
            None => Err(ReplayError::Io(self.explain("its exit status is unknown"))),
        }
    }

    /// Whether the binary has exited, without reaping it (waitid with WNOWAIT).
    fn exited(&self) -> io::Result<bool> {
        // SAFETY: an all-zero siginfo_t is a valid value to be filled in.
        let mut info: libc::siginfo_t = unsafe { std::mem::zeroed() };
        let flags = libc::WEXITED | libc::WNOHANG | libc::WNOWAIT;
        // SAFETY: waitid on our own child, writing into `info`.
        if unsafe { libc::waitid(libc::P_PID, self.child.id(), &mut info, flags) } < 0 {
            return Err(io::Error::last_os_error());
        }
        // SAFETY: waitid filled `info` (si_pid stays 0 while the child runs).
        Ok(unsafe { info.si_pid() } != 0)
    }
}

impl Drop for ExternalLaw {
    fn drop(&mut self) {
        self.kill_group();
    }
}

impl Controller for ExternalLaw {
    fn name(&self) -> &str {
        &self.name
    }

    fn step(&mut self, input: &ControlInput) -> asv_controller::Command {
        if self.failure.is_none() {
            match self.exchange(input) {
                Ok((tau, gains)) => return asv_node::replay::command_of(tau, gains),
                Err(e) => {
                    self.kill_group();
                    self.failure = Some(format!("tick {}: {e}", input.k));
                }
            }
        }
        asv_node::replay::command_of([f64::NAN; 3], [f64::NAN; 9])
    }

    fn handover(&self) -> asv_controller::Handover {
        asv_controller::Handover::default()
    }

    fn restore(&mut self, _: &asv_controller::Handover) -> bool {
        false
    }

    fn resume(&mut self, _: &ControlInput, _: &[f64; 3]) {}
}
