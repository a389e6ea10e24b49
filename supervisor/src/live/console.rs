//! Where the lines of a live run go: every child's stderr and the supervisor's own log, each
//! line whole, behind its source's prefix (`[plant]`, `[controller#2]`), printed above the
//! progress bar instead of through it, and kept in the run folder's `logs/` (`plant.log`,
//! `controller.log`, `reference.log`, `bridge.log`, `supervisor.log`), each bounded in size.
//!
//! The children write into pipes that one thread per child reads ([`forward`]); nothing of
//! this runs in a tick path (the loop processes only write to their stderr). Lines that come
//! before the run has its folder (the processes start before tick 0) are kept, bounded, and
//! written when it has one ([`open_logs`]).

use std::fs::File;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use asv_run_folder::logs::{LOGS_DIR, LOG_SUFFIX, MAX_LOG_BYTES};

/// The longest line kept whole, bytes; a longer one is cut into lines of this length.
pub const MAX_LINE_BYTES: usize = 4096;
/// Bytes kept for the logs before the run has its folder (then dropped and counted).
const MAX_EARLY_BYTES: usize = 256 << 10;

struct LogFile {
    name: &'static str,
    file: File,
    written: u64,
    dropped: u64,
}

#[derive(Default)]
struct Console {
    bar: Option<indicatif::ProgressBar>,
    /// Between [`begin`] and [`close_logs`]: lines are kept for the run's logs.
    collecting: bool,
    dir: Option<PathBuf>,
    files: Vec<LogFile>,
    early: Vec<(&'static str, String)>,
    early_bytes: usize,
    early_dropped: u64,
    /// Each forwarded source's last non-empty line, and whether its pipe is still open.
    tails: Vec<Tail>,
}

/// What a source said last: a refused swap tells its caller (`asv swap`) why.
struct Tail {
    prefix: String,
    last: String,
    open: bool,
}

/// Sources whose last line is kept (the newest; a run has a few controllers at once).
const MAX_TAILS: usize = 64;

static CONSOLE: Mutex<Option<Console>> = Mutex::new(None);
/// Forwarding threads still reading a child's stderr.
static FORWARDING: AtomicUsize = AtomicUsize::new(0);
/// How long [`close_logs`] waits for the forwarders to read the last lines of children that
/// are gone (their pipes are at their end once the child's group is).
const DRAIN_WAIT: Duration = Duration::from_secs(2);

fn with<R>(f: impl FnOnce(&mut Console) -> R) -> R {
    let mut guard = CONSOLE.lock().unwrap_or_else(|p| p.into_inner());
    f(guard.get_or_insert_with(Console::default))
}

/// Prints `line` (one line, no newline) to stderr in one write, above the progress bar if
/// one is shown, and keeps it in `logs/<log>.log`.
pub fn line(log: &'static str, prefix: &str, line: &str) {
    let shown = format!("{prefix}{line}\n");
    with(|c| {
        if let Some(t) = c.tails.iter_mut().find(|t| t.prefix == prefix) {
            if !line.trim().is_empty() {
                t.last = line.to_string();
            }
        }
        match &c.bar {
            Some(bar) => bar.suspend(|| write_stderr(&shown)),
            None => write_stderr(&shown),
        }
        c.keep(log, format!("{prefix}{line}"));
    });
}

fn write_stderr(text: &str) {
    let _ = std::io::stderr().lock().write_all(text.as_bytes());
}

/// A run begins: its lines are kept from now on, for its logs (those of an earlier run in
/// this process, such as `asv bench`'s, are gone).
pub fn begin() {
    with(|c| {
        c.collecting = true;
        c.early.clear();
        c.early_bytes = 0;
        c.early_dropped = 0;
    });
}

/// Shows the lines above `bar` from now on (`None`: the bar is gone).
pub fn set_bar(bar: Option<indicatif::ProgressBar>) {
    with(|c| c.bar = bar);
}

/// Starts the run's logs in `dir/logs/` (0700; each file created new, 0600, never through a
/// link, named `NAME.log.partial` until [`close_logs`]), with the lines kept so far.
pub fn open_logs(dir: &Path) -> Result<(), asv_files::WriteError> {
    use std::os::unix::fs::DirBuilderExt;
    let logs = dir.join(LOGS_DIR);
    std::fs::DirBuilder::new()
        .mode(0o700)
        .create(&logs)
        .map_err(asv_files::write_err(&logs, "creating the folder"))?;
    with(|c| {
        c.dir = Some(logs);
        let early = std::mem::take(&mut c.early);
        for (log, text) in early {
            c.keep(log, text);
        }
        if c.early_dropped > 0 {
            let n = c.early_dropped;
            c.keep(
                "supervisor",
                format!("[supervisor] {n} bytes of early lines dropped"),
            );
        }
    });
    Ok(())
}

/// Ends the run's logs once the children's last lines are read (at most [`DRAIN_WAIT`]):
/// each file gets its final name. Lines from now on are printed only.
pub fn close_logs() -> Result<(), asv_files::WriteError> {
    let deadline = Instant::now() + DRAIN_WAIT;
    while FORWARDING.load(Ordering::Acquire) > 0 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(5));
    }
    let (dir, files) = with(|c| {
        c.collecting = false;
        c.early.clear();
        (c.dir.take(), std::mem::take(&mut c.files))
    });
    let Some(dir) = dir else { return Ok(()) };
    for mut f in files {
        if f.dropped > 0 {
            let _ = writeln!(
                f.file,
                "[asv] {} bytes dropped past {MAX_LOG_BYTES}",
                f.dropped
            );
        }
        drop(f.file);
        asv_files::commit(&dir, &format!("{}{LOG_SUFFIX}", f.name))?;
    }
    Ok(())
}

impl Console {
    /// Appends `text` to its log, or keeps it for later while there is no folder.
    fn keep(&mut self, log: &'static str, text: String) {
        let Some(dir) = self.dir.clone() else {
            if !self.collecting {
                return;
            }
            if self.early_bytes + text.len() <= MAX_EARLY_BYTES {
                self.early_bytes += text.len();
                self.early.push((log, text));
            } else {
                self.early_dropped += text.len() as u64;
            }
            return;
        };
        let i = match self.files.iter().position(|f| f.name == log) {
            Some(i) => i,
            None => match asv_files::create_partial(&dir, &format!("{log}{LOG_SUFFIX}")) {
                Ok((_, file)) => {
                    self.files.push(LogFile {
                        name: log,
                        file,
                        written: 0,
                        dropped: 0,
                    });
                    self.files.len() - 1
                }
                Err(e) => {
                    write_stderr(&format!("warning: {e}; {log}'s lines are not kept\n"));
                    return;
                }
            },
        };
        let f = &mut self.files[i];
        let n = text.len() as u64 + 1;
        if f.written + n > MAX_LOG_BYTES {
            f.dropped += n;
            return;
        }
        if writeln!(f.file, "{text}").is_ok() {
            f.written += n;
        }
    }
}

/// Reads `input` (a child's stderr) to its end, line by line (a line longer than
/// [`MAX_LINE_BYTES`] is cut), handing each to [`line`] with `prefix`; on its own thread, so
/// that a child that writes much is never blocked on a full pipe by the supervision loop.
pub fn forward(input: impl Read + Send + 'static, log: &'static str, prefix: String) {
    FORWARDING.fetch_add(1, Ordering::AcqRel);
    with(|c| {
        c.tails.retain(|t| t.prefix != prefix);
        if c.tails.len() >= MAX_TAILS {
            let oldest_closed = c.tails.iter().position(|t| !t.open).unwrap_or(0);
            c.tails.remove(oldest_closed);
        }
        c.tails.push(Tail {
            prefix: prefix.clone(),
            last: String::new(),
            open: true,
        });
    });
    let ended = prefix.clone();
    let spawned = std::thread::Builder::new()
        .name(format!("stderr {log}"))
        .spawn(move || {
            let mut r = BufReader::with_capacity(MAX_LINE_BYTES, input);
            let mut buf = Vec::with_capacity(MAX_LINE_BYTES);
            loop {
                buf.clear();
                match r
                    .by_ref()
                    .take(MAX_LINE_BYTES as u64)
                    .read_until(b'\n', &mut buf)
                {
                    Ok(0) | Err(_) => break,
                    Ok(_) => {
                        while buf.last().is_some_and(|b| *b == b'\n' || *b == b'\r') {
                            buf.pop();
                        }
                        line(log, &prefix, &String::from_utf8_lossy(&buf));
                    }
                }
            }
            with(|c| {
                if let Some(t) = c.tails.iter_mut().find(|t| t.prefix == ended) {
                    t.open = false;
                }
            });
            FORWARDING.fetch_sub(1, Ordering::AcqRel);
        });
    if let Err(e) = spawned {
        FORWARDING.fetch_sub(1, Ordering::AcqRel);
        tracing::warn!("cannot read {log}'s stderr: {e}");
    }
}

/// The last non-empty line the source with `prefix` wrote (its prefix left out), once its
/// pipe is at its end or `wait` has passed: a child that just exited has its last lines in
/// flight still.
pub fn last_line(prefix: &str, wait: Duration) -> Option<String> {
    let deadline = Instant::now() + wait;
    loop {
        let (last, open) = with(|c| {
            c.tails
                .iter()
                .find(|t| t.prefix == prefix)
                .map_or((None, false), |t| (Some(t.last.clone()), t.open))
        });
        if !open || Instant::now() >= deadline {
            return last.filter(|l| !l.is_empty());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The supervisor's own log as `tracing` writes it: each event's lines to [`line`] as
/// `supervisor`, so that they too come above the bar and into `logs/supervisor.log`.
#[derive(Debug, Default)]
pub struct SupervisorLog(Vec<u8>);

impl Write for SupervisorLog {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        if self.0.len() < MAX_LINE_BYTES * 4 {
            self.0.extend_from_slice(b);
        }
        Ok(b.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Drop for SupervisorLog {
    fn drop(&mut self) {
        let text = String::from_utf8_lossy(&self.0);
        for l in text.lines() {
            line("supervisor", "", l);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_keeps_its_lines_early_and_late_bounded_and_whole() {
        let dir = tempfile::tempdir().expect("temp dir");
        line("plant", "[plant] ", "before the run: printed only");
        begin();
        line("plant", "[plant] ", "before the folder");
        open_logs(dir.path()).expect("logs");
        let (mut w, r) = std::os::unix::net::UnixStream::pair().expect("a pipe");
        forward(r, "controller", "[controller#1] ".into());
        let long = "x".repeat(MAX_LINE_BYTES + 10);
        writeln!(w, "one\ntwo\n{long}").expect("written");
        drop(w);
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        let partial = dir.path().join("logs/controller.log.partial");
        while std::fs::read_to_string(&partial).map_or(0, |t| t.lines().count()) < 4 {
            assert!(std::time::Instant::now() < deadline, "the lines never came");
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        close_logs().expect("closed");
        let plant = std::fs::read_to_string(dir.path().join("logs/plant.log")).expect("plant");
        assert_eq!(plant, "[plant] before the folder\n");
        let c = std::fs::read_to_string(dir.path().join("logs/controller.log")).expect("c");
        let lines: Vec<&str> = c.lines().collect();
        assert_eq!(lines[..2], ["[controller#1] one", "[controller#1] two"]);
        assert_eq!(lines[2].len(), "[controller#1] ".len() + MAX_LINE_BYTES);
        assert_eq!(lines[3], "[controller#1] xxxxxxxxxx");
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(dir.path().join("logs/plant.log"))
            .expect("stat")
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600);
    }
}
