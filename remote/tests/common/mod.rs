//! What the bridge's integration tests share: child processes killed on failure, iceoryx2
//! prefixes removed at the end, free loopback ports, credentials files.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Write};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

pub const BIN: &str = env!("CARGO_BIN_EXE_asv-bridge");

/// A child killed (and reaped) when dropped, so a failing test leaves none behind.
pub struct Proc {
    pub child: Child,
    pub stdout: Option<Receiver<String>>,
    pub name: &'static str,
}

impl Proc {
    /// Runs `asv-bridge ARGS`, its stdout lines readable through [`Proc::wait_line`].
    pub fn spawn(name: &'static str, args: &[String]) -> Proc {
        let mut child = Command::new(BIN)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start asv-bridge");
        let out = child.stdout.take().expect("stdout");
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        Proc {
            child,
            stdout: Some(rx),
            name,
        }
    }

    /// Waits up to `timeout` for the line `want` on stdout.
    pub fn wait_line(&mut self, want: &str, timeout: Duration) -> bool {
        let rx = self.stdout.as_ref().expect("stdout");
        let end = Instant::now() + timeout;
        while let Some(left) = end.checked_duration_since(Instant::now()) {
            match rx.recv_timeout(left) {
                Ok(line) if line == want => return true,
                Ok(_) => {}
                Err(_) => return false,
            }
        }
        false
    }

    /// Waits up to `timeout` for the exit; `None` if it is still running.
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let end = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().expect("try_wait") {
                return Some(status);
            }
            if Instant::now() >= end {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Everything it wrote on stderr (after it exited).
    pub fn stderr(&mut self) -> String {
        let mut s = String::new();
        if let Some(mut e) = self.child.stderr.take() {
            let _ = std::io::Read::read_to_string(&mut e, &mut s);
        }
        s
    }

    /// SIGTERM, as a supervisor stops it.
    pub fn terminate(&self) {
        // SAFETY: kill with a pid we started and have not reaped.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Removes the iceoryx2 files of its prefixes when dropped (declare it before the
/// processes, so it drops after them).
pub struct Prefixes(pub Vec<String>);

impl Drop for Prefixes {
    fn drop(&mut self) {
        for p in &self.0 {
            let _ = asv_ipc::cleanup_dead_nodes(p);
            let _ = asv_ipc::remove_prefix_files(p);
        }
    }
}

/// A loopback port nobody listened on a moment ago.
pub fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    l.local_addr().expect("addr").port()
}

/// Writes `text` to `dir/name` with `mode`.
pub fn write_file(dir: &Path, name: &str, text: &str, mode: u32) -> PathBuf {
    let p = dir.join(name);
    let mut f = std::fs::File::create(&p).expect("create");
    f.write_all(text.as_bytes()).expect("write");
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).expect("chmod");
    p
}

/// The arguments of a vessel on `prefix` (also the run id) at `port`.
pub fn vessel_args(prefix: &str, port: u16, dir: &Path, credentials: Option<&Path>) -> Vec<String> {
    let scenario = write_file(
        dir,
        "scenario.toml",
        "# a test scenario\nduration = 5.0\n",
        0o644,
    );
    let mut a: Vec<String> = [
        "vessel",
        "--run",
        prefix,
        "--prefix",
        prefix,
        "--listen",
        &format!("tcp/127.0.0.1:{port}"),
        "--scenario",
        scenario.to_str().expect("utf-8"),
        "--stats",
        dir.join("vessel-stats.json").to_str().expect("utf-8"),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    if let Some(c) = credentials {
        a.extend(["--credentials".into(), c.to_str().expect("utf-8").into()]);
    }
    a
}

/// The arguments of a shore of run `run` on `prefix`, connecting to `port`.
pub fn shore_args(run: &str, prefix: &str, port: u16, credentials: Option<&Path>) -> Vec<String> {
    let mut a: Vec<String> = [
        "shore",
        "--run",
        run,
        "--prefix",
        prefix,
        "--connect",
        &format!("tcp/127.0.0.1:{port}"),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    if let Some(c) = credentials {
        a.extend(["--credentials".into(), c.to_str().expect("utf-8").into()]);
    }
    a
}

/// The vessel's `--stats` JSON.
pub fn stats(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("vessel-stats.json")).expect("stats written");
    serde_json::from_str(&text).expect("stats JSON")
}

/// A stand-in for the vessel's supervisor: answers every JOIN on `prefix`'s swap services
/// with epoch `grant` (others are refused) until `stop` is set; returns how many it served.
/// It returns once subscribed.
pub fn fake_supervisor(
    prefix: &str,
    grant: u32,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> std::thread::JoinHandle<u32> {
    use asv_ipc::samples::{SwapReply, SwapRequest};
    let prefix = prefix.to_string();
    let (ready, subscribed) = std::sync::mpsc::sync_channel(1);
    let thread = std::thread::spawn(move || {
        let s = asv_ipc::Session::open(&prefix, "supervisor").expect("supervisor session");
        let requests = s.poller::<SwapRequest>(16).expect("requests");
        let replies = s.sender::<SwapReply>().expect("replies");
        let _ = ready.send(());
        let mut served = 0;
        let end = Instant::now() + Duration::from_secs(60);
        while !stop.load(std::sync::atomic::Ordering::Relaxed) && Instant::now() < end {
            let mut got = Vec::new();
            requests.drain(&mut |r| got.push(r)).expect("drain");
            for r in got {
                let ok = r.mode == SwapRequest::JOIN;
                let reply = SwapReply {
                    id: r.id,
                    status: u32::from(!ok),
                    epoch: if ok { grant } else { 0 },
                    ..SwapReply::default()
                };
                replies.send(reply).expect("reply");
                served += 1;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        served
    });
    // A request sent before the subscription exists reaches nobody (no history): wait.
    subscribed
        .recv_timeout(Duration::from_secs(10))
        .expect("the stand-in supervisor subscribes");
    thread
}

/// A JOIN sent on `prefix`'s swap services, as `asv join` sends it to the shore bridge;
/// the reply.
pub fn join_through(prefix: &str, name: &str) -> asv_ipc::samples::SwapReply {
    use asv_ipc::samples::{SwapReply, SwapRequest};
    let s = asv_ipc::Session::open(prefix, "join").expect("join session");
    let replies = s.receiver::<SwapReply>().expect("replies");
    let requests = s.sender::<SwapRequest>().expect("requests");
    let mut req = SwapRequest {
        id: 42,
        mode: SwapRequest::JOIN,
        ..SwapRequest::default()
    };
    req.bin[..name.len()].copy_from_slice(name.as_bytes());
    req.bin_len = name.len() as u32;
    let end = Instant::now() + Duration::from_secs(30);
    // The shore's subscriber may not be connected yet: repeat until answered.
    loop {
        requests.send(req).expect("request");
        if let Some(r) = replies
            .recv_blocking(Duration::from_millis(500))
            .expect("reply")
        {
            return r;
        }
        assert!(Instant::now() < end, "no answer to the join");
    }
}
