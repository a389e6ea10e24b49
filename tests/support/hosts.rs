//! Two hosts on one machine, for the tests of a run across hosts (the vessel and the shore).
//!
//! Each [`Host`] is a network namespace and a mount namespace, held open by a long-lived
//! holder process (`unshare --net --mount --propagation private`) that mounts a tmpfs of its
//! own on `/dev/shm` and on `/tmp` and brings its loopback up. The two network namespaces are
//! joined by one veth pair, created directly inside them (it never exists in the machine's own
//! namespace), with `10.77.X.1/30` on host A's end and `10.77.X.2/30` on host B's: no other
//! interface, no route and no address leaves them, so nothing a test sends can reach
//! anything but loopback and the other host. So, between the hosts and the real machine:
//!
//! - iceoryx2's shared memory (`/dev/shm`), the session registry (`/tmp/asv-<uid>/`; the
//!   commands a host starts get no `XDG_RUNTIME_DIR` and `TMPDIR=/tmp`) and anything else
//!   under `/tmp` are each host's own;
//! - the rest of the file system is shared: the binaries under `target/`, the repository, and
//!   [`Hosts::scratch`], a private (0700) folder under the target folder through which a test
//!   hands files (scenarios, credentials) to the hosts — a temp dir under the real `/tmp`
//!   is not visible in a host;
//! - the pid namespace is shared: a host's processes have their ordinary pids, `/proc` shows
//!   them, signals reach them.
//!
//! A command runs in a host through [`Host::command`] or [`Host::enter`]: the child enters
//! the holder's namespaces (`setns`) between fork and exec, keeps the working directory it
//! was given (`nsenter -m` would reset it to `/`), and starts its own process group.
//! [`Host::spawn`] returns a [`HostChild`] guard that kills that group when dropped.
//!
//! Teardown ([`Hosts`]'s `Drop`, also when the test panics): every process in either host's
//! namespaces is killed (the holders, whatever a test started there, and what those started,
//! in whichever process group), which frees the namespaces and with them the veth pair and
//! the tmpfs mounts; the scratch folder is removed. (Each `Host` holds its namespaces open
//! until then: processes are found by their namespaces' inode numbers, which the kernel
//! gives to new namespaces once the old ones are freed, so an unheld number could name
//! another test's host.) Should the test process itself be killed
//! (no `Drop`), each holder sees its owner gone within a second, kills every process in its
//! network namespace and exits.
//!
//! Creating namespaces needs root (or CAP_SYS_ADMIN and CAP_NET_ADMIN): without them
//! [`Hosts::new`] panics and says so. The tests that use it never skip.
// `dead_code`: allowed for the whole `support` module tree in support/mod.rs.

use std::ffi::CString;
use std::io::{BufRead, BufReader, Read};
use std::net::Ipv4Addr;
use std::os::unix::fs::DirBuilderExt;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

/// How long a holder may take to set its namespaces up.
const READY_WITHIN: Duration = Duration::from_secs(20);

/// How long one `ip` command may take.
const IP_WITHIN: Duration = Duration::from_secs(20);

/// How long [`Host::sh`] may take.
const SH_WITHIN: Duration = Duration::from_secs(60);

/// How long a run may take to be listed by its host's `asv status` ([`Host::running`]).
const LISTED_WITHIN: Duration = Duration::from_secs(30);

/// How long [`Host::asv`] may take.
const ASV_WITHIN: Duration = Duration::from_secs(120);

/// How long teardown keeps killing the processes of a host's namespaces.
const TEARDOWN_WITHIN: Duration = Duration::from_secs(10);

/// How often a wait looks again.
const POLL: Duration = Duration::from_millis(10);

/// Counts the [`Hosts`] this test process made: with the pid, it names their interfaces and
/// scratch folders.
static NEXT: AtomicU32 = AtomicU32::new(0);

/// The holder's script (`$1`: the test process's pid; `$2`: the repository, real path). It
/// prints `ready` once its mounts and loopback are up, then waits for its owner; it is
/// normally killed long before that ends. If the owner dies without tearing down (killed),
/// it kills every process of its network namespace and exits, which frees the namespaces.
///
/// A repository cloned under `/tmp` (a `mktemp -d` clone) would vanish under the host's own
/// `/tmp`: it is bound aside first, then moved back onto the same path in the new `/tmp`, so
/// the host sees the binaries and the scenarios, and nothing else of the machine's `/tmp`.
const HOLDER: &str = r#"set -e
mount -t tmpfs -o mode=1777 tmpfs /dev/shm
case "$2" in
  /tmp/*)
    mkdir /dev/shm/.repo
    mount --bind "$2" /dev/shm/.repo
    mount -t tmpfs -o mode=1777 tmpfs /tmp
    mkdir -p "$2"
    mount --move /dev/shm/.repo "$2"
    rmdir /dev/shm/.repo
    ;;
  *) mount -t tmpfs -o mode=1777 tmpfs /tmp ;;
esac
ip link set lo up
echo ready
exec </dev/null >/dev/null 2>&1
set +e
while kill -0 "$1"; do sleep 1; done
me=$(readlink /proc/$$/ns/net)
for round in 1 2 3; do
  for p in /proc/[0-9]*; do
    n=${p#/proc/}
    [ "$n" != "$$" ] && [ "$(readlink "$p/ns/net")" = "$me" ] && kill -9 "$n"
  done
done
"#;

/// Why [`Hosts::new`] failed when namespaces cannot be made.
const NEED_PRIVILEGE: &str = "tests/support/hosts.rs makes network and mount namespaces \
     (unshare --net --mount, ip link add ... type veth), which needs root or CAP_SYS_ADMIN and \
     CAP_NET_ADMIN: run the tests as root (e.g. `sudo -E cargo test ...`) or in a container \
     started with --privileged (or --cap-add SYS_ADMIN --cap-add NET_ADMIN); these tests do \
     not skip";

/// Two hosts joined by one link: `a` (10.77.X.1) and `b` (10.77.X.2). See the module docs.
pub struct Hosts {
    pub a: Host,
    pub b: Host,
    scratch: PathBuf,
}

/// One host: its holder process and the identity of its namespaces.
pub struct Host {
    name: &'static str,
    /// The holder (its own process group); `None` once torn down.
    holder: Option<HostChild>,
    pid: u32,
    net_ns: u64,
    mnt_ns: u64,
    /// `/proc/<holder>/ns/{net,mnt}`, open: the namespaces live, and their inode numbers
    /// (which the kernel reuses once a namespace is freed) stay theirs, until teardown has
    /// killed every process in them.
    pins: Option<[std::fs::File; 2]>,
    iface: String,
    addr: Ipv4Addr,
}

impl Hosts {
    /// Makes the two hosts and their link (up). Panics, saying why, when namespaces cannot
    /// be made (see the module docs) or anything else fails; what was made by then is
    /// removed.
    pub fn new() -> Self {
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let pid = std::process::id();
        // A pid is below 2^22 (6 hex digits): the tag is unique per test process and
        // instance, and the interface names ("av" + 10 + side) stay within 15 characters.
        let tag = format!("{pid:06x}{:04x}", n & 0xffff);
        // The addresses exist only inside the pair's namespaces, so two pairs with the same X
        // would not collide either; X still differs between neighbours for readable logs.
        let x = (pid.wrapping_mul(7).wrapping_add(n) % 256) as u8;
        let mut a = Host::start("a", format!("av{tag}a"), Ipv4Addr::new(10, 77, x, 1));
        let mut b = Host::start("b", format!("av{tag}b"), Ipv4Addr::new(10, 77, x, 2));
        let link = output_within(
            Command::new("ip")
                .args(["link", "add", &a.iface, "netns", &a.pid.to_string()])
                .args(["type", "veth", "peer", "name", &b.iface, "netns"])
                .arg(b.pid.to_string()),
            IP_WITHIN,
        );
        if !link.status.success() {
            a.teardown();
            b.teardown();
            panic!(
                "Hosts: `ip link add {} netns {} type veth peer name {} netns {}` failed: \
                 {}\n{NEED_PRIVILEGE}",
                a.iface,
                a.pid,
                b.iface,
                b.pid,
                String::from_utf8_lossy(&link.stderr).trim()
            );
        }
        let scratch = make_scratch(&tag);
        let hosts = Self { a, b, scratch };
        for h in [&hosts.a, &hosts.b] {
            h.ip(&["addr", "add", &format!("{}/30", h.addr), "dev", &h.iface]);
            h.ip(&["link", "set", &h.iface, "up"]);
        }
        hosts
    }

    /// Takes the link down (host A's end: `ip link set <veth> down`) or up again. While it is
    /// down, A has no route to B (a connect fails at once, "network unreachable") and B's
    /// end has no carrier (B's packets are dropped: a connect times out); an established
    /// TCP connection sees nothing but silence. Addresses and routes come back with `up`.
    pub fn set_link(&self, up: bool) {
        self.a
            .ip(&["link", "set", &self.a.iface, if up { "up" } else { "down" }]);
    }

    /// A private (0700) folder of the real file system, visible to the test and to both
    /// hosts (unlike the real `/tmp`), removed at teardown: where a test puts the files it
    /// hands a host.
    pub fn scratch(&self) -> &Path {
        &self.scratch
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        let mut problems = self.a.teardown();
        problems.extend(self.b.teardown());
        for iface in [&self.a.iface, &self.b.iface] {
            // Created inside the namespaces, the veth never is in the machine's own; should
            // it be (an interrupted setup of another kind), it goes.
            let shown = Command::new("ip")
                .args(["link", "show", "dev", iface])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status();
            if shown.is_ok_and(|s| s.success()) {
                let _ = Command::new("ip")
                    .args(["link", "del", "dev", iface])
                    .status();
                problems.push(format!("veth {iface} was in the machine's namespace"));
            }
        }
        if let Err(e) = std::fs::remove_dir_all(&self.scratch) {
            if e.kind() != std::io::ErrorKind::NotFound {
                problems.push(format!("removing {}: {e}", self.scratch.display()));
            }
        }
        if !problems.is_empty() {
            if std::thread::panicking() {
                eprintln!("Hosts teardown: {}", problems.join("; "));
            } else {
                panic!("Hosts teardown: {}", problems.join("; "));
            }
        }
    }
}

impl Host {
    /// Starts the holder and waits for its `ready`.
    fn start(name: &'static str, iface: String, addr: Ipv4Addr) -> Self {
        let mut cmd = Command::new("unshare");
        cmd.args(["--net", "--mount", "--propagation", "private", "--"])
            .args(["sh", "-c", HOLDER, "asv-test-host"])
            .arg(std::process::id().to_string())
            .arg(repo_root())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .process_group(0);
        let mut holder = HostChild::spawn(&mut cmd)
            .unwrap_or_else(|e| panic!("Hosts: cannot start `unshare` (util-linux): {e}"));
        if let Err(why) = holder.line_within("ready", READY_WITHIN) {
            let o = holder.wait_within(Duration::from_secs(5));
            panic!(
                "Hosts: host {name}'s namespaces were not made ({why}): `unshare --net \
                 --mount` then `mount -t tmpfs` and `ip link set lo up` said: {} ({})\n\
                 {NEED_PRIVILEGE}",
                String::from_utf8_lossy(&o.stderr).trim(),
                o.status
            );
        }
        let pid = holder.id();
        let mut host = Self {
            name,
            holder: Some(holder),
            pid,
            net_ns: 0,
            mnt_ns: 0,
            pins: None,
            iface,
            addr,
        };
        let pin = |kind: &str| std::fs::File::open(format!("/proc/{pid}/ns/{kind}"));
        let (Ok(net), Ok(mnt)) = (pin("net"), pin("mnt")) else {
            host.teardown();
            panic!("Hosts: cannot open /proc/{pid}/ns of host {name}'s holder");
        };
        let (net_ns, mnt_ns) = (inode(&net), inode(&mnt));
        let own = (
            ns_inode(std::process::id(), "net"),
            ns_inode(std::process::id(), "mnt"),
        );
        if own.0 == Some(net_ns) || own.1 == Some(mnt_ns) {
            // Teardown kills by namespace: never with the machine's own.
            drop(host.holder.take());
            panic!("Hosts: host {name}'s holder is in the test's own namespaces\n{NEED_PRIVILEGE}");
        }
        host.pins = Some([net, mnt]);
        host.net_ns = net_ns;
        host.mnt_ns = mnt_ns;
        host
    }

    /// `a` or `b`.
    pub fn name(&self) -> &str {
        self.name
    }

    /// This host's address on the link.
    pub fn addr(&self) -> Ipv4Addr {
        self.addr
    }

    /// This host's end of the veth pair (the interface's name inside the host).
    pub fn iface(&self) -> &str {
        &self.iface
    }

    /// The holder's pid (`/proc/<pid>/ns/{net,mnt}` are this host's namespaces).
    pub fn holder_pid(&self) -> u32 {
        self.pid
    }

    /// The inode numbers of this host's network and mount namespaces (`readlink
    /// /proc/<pid>/ns/net` is `net:[<inode>]`); the kernel reuses them once the namespaces
    /// are gone.
    pub fn namespaces(&self) -> (u64, u64) {
        (self.net_ns, self.mnt_ns)
    }

    /// Every process in this host's namespaces, the holder's included.
    pub fn processes(&self) -> Vec<u32> {
        in_namespaces(self.net_ns, self.mnt_ns)
    }

    /// Makes `cmd` run in this host: the child enters this host's network and mount
    /// namespaces between fork and exec, in its own process group, in the working directory
    /// `cmd` is given (set before or after this call), without `XDG_RUNTIME_DIR` and with
    /// `TMPDIR=/tmp` (so that the session registry is the host's). Its stdio is left as it is.
    /// Spawning fails if this host is gone, or if the working directory is one the host does
    /// not have (under the machine's `/tmp` or `/dev/shm`: "No such file or directory").
    pub fn enter<'c>(&self, cmd: &'c mut Command) -> &'c mut Command {
        let ns = [
            (self.ns_path("net"), libc::CLONE_NEWNET, self.net_ns),
            (self.ns_path("mnt"), libc::CLONE_NEWNS, self.mnt_ns),
        ];
        cmd.process_group(0)
            .env_remove("XDG_RUNTIME_DIR")
            .env("TMPDIR", "/tmp");
        // SAFETY: the closure only makes system calls (getcwd, open, fstat, setns, chdir) on
        // memory it owns, nothing that allocates or takes a lock: it is safe between fork and
        // exec.
        unsafe { cmd.pre_exec(move || enter_namespaces(&ns)) }
    }

    /// `program` to run in this host ([`Host::enter`]), stdin closed, stdout and stderr piped.
    pub fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut cmd = Command::new(program);
        cmd.stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        self.enter(&mut cmd);
        cmd
    }

    /// Starts `cmd` in this host ([`Host::enter`] is applied, again if it was already): the
    /// guard kills its process group when dropped; teardown kills whatever else it started.
    pub fn spawn(&self, cmd: &mut Command) -> HostChild {
        self.enter(cmd);
        HostChild::spawn(cmd).unwrap_or_else(|e| panic!("host {}: {cmd:?}: {e}", self.name))
    }

    /// Runs `cmd` in this host to its end, stdin closed and output captured; panics if it
    /// takes longer than `limit` (it is killed).
    pub fn output_within(&self, cmd: &mut Command, limit: Duration) -> Output {
        cmd.stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        self.spawn(cmd).wait_within(limit)
    }

    /// `sh -c SCRIPT` in this host, to its end (at most a minute).
    pub fn sh(&self, script: &str) -> Output {
        self.output_within(Command::new("sh").args(["-c", script]), SH_WITHIN)
    }

    /// `asv ARGS` in this host from the repository root, without the caller's `RUST_LOG`, to
    /// its end (at most two minutes).
    pub fn asv(&self, args: &[&str]) -> Output {
        let mut cmd = super::asv_command();
        cmd.args(args)
            .current_dir(super::repo())
            .env_remove("RUST_LOG");
        self.output_within(&mut cmd, ASV_WITHIN)
    }

    /// `asv run ARGS -q` in this host as [`super::asv_run`] makes it (from the repository
    /// root, stdin closed; here stdout and stderr captured), once its loop processes run and
    /// this host's `asv status` lists it; see [`HostRunning`].
    pub fn running(&self, args: &[&str]) -> HostRunning {
        let mut cmd = super::asv_run(args);
        cmd.stdout(Stdio::piped());
        let child = self.spawn(&mut cmd);
        let (kids, prefix) = super::wait_for_loop(child.id(), 3);
        let run = HostRunning {
            sup: child.id(),
            child: Some(child),
            prefix,
            kids,
        };
        let deadline = Instant::now() + LISTED_WITHIN;
        loop {
            let o = self.asv(&["status"]);
            if String::from_utf8_lossy(&o.stdout).contains(&run.prefix) {
                return run;
            }
            assert!(
                Instant::now() < deadline,
                "host {}: run {} was not listed by its asv status within {LISTED_WITHIN:?}",
                self.name,
                run.prefix
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// `ip ARGS` in this host, which must succeed.
    fn ip(&self, args: &[&str]) {
        let o = self.output_within(Command::new("ip").args(args), IP_WITHIN);
        assert!(
            o.status.success(),
            "host {}: ip {}: {}",
            self.name,
            args.join(" "),
            String::from_utf8_lossy(&o.stderr).trim()
        );
    }

    fn ns_path(&self, kind: &str) -> CString {
        CString::new(format!("/proc/{}/ns/{kind}", self.pid)).expect("no NUL in the path")
    }

    /// Kills every process in this host's namespaces until there is none (bounded); says so
    /// if some remain.
    fn kill_all(&self) -> Option<String> {
        // Never by the machine's own namespaces (checked at start already), nor before they
        // are known.
        let own = (
            ns_inode(std::process::id(), "net"),
            ns_inode(std::process::id(), "mnt"),
        );
        if self.pins.is_none() || own.0 == Some(self.net_ns) || own.1 == Some(self.mnt_ns) {
            return None;
        }
        let deadline = Instant::now() + TEARDOWN_WITHIN;
        loop {
            let left = self.processes();
            if left.is_empty() {
                return None;
            }
            if Instant::now() > deadline {
                return Some(format!(
                    "host {}: processes {left:?} still in its namespaces after {TEARDOWN_WITHIN:?}",
                    self.name
                ));
            }
            for p in left {
                super::kill(p, libc::SIGKILL);
            }
            std::thread::sleep(POLL);
        }
    }

    /// Kills every process of this host's namespaces and reaps the holder; returns what went
    /// wrong. Idempotent.
    fn teardown(&mut self) -> Vec<String> {
        let Some(holder) = self.holder.take() else {
            return Vec::new();
        };
        kill_group(self.pid);
        let problems = self.kill_all().into_iter().collect();
        drop(holder); // kills its group again and reaps it
                      // Nothing is left in the namespaces: they go with the pins, and the veth pair and
                      // the tmpfs mounts with them.
        self.pins = None;
        problems
    }
}

impl Drop for Host {
    fn drop(&mut self) {
        // After Hosts::drop this has nothing left to do; it matters when Hosts::new fails
        // half-way.
        for p in self.teardown() {
            eprintln!("Hosts teardown: {p}");
        }
    }
}

/// An `asv run` in a host ([`Host::running`]), like [`super::Running`]: if the test fails
/// half-way, its loop processes and its process group are killed (and teardown kills
/// anything else it left in the host).
pub struct HostRunning {
    child: Option<HostChild>,
    pub sup: u32,
    pub prefix: String,
    pub kids: Vec<(u32, String)>,
}

impl HostRunning {
    /// Waits for the end of the run (at most `within`, else the test fails).
    pub fn finish(mut self, within: Duration) -> Output {
        self.child
            .take()
            .expect("the run is there until it finishes")
            .wait_within(within)
    }
}

impl Drop for HostRunning {
    fn drop(&mut self) {
        if self.child.is_some() {
            for (pid, _) in &self.kids {
                super::kill(*pid, libc::SIGKILL);
            }
        }
    }
}

/// A child started in a host (or a holder): its process group is killed when the guard is
/// dropped. Its stdout and stderr, when piped, are read as they come (the test never blocks
/// on a full pipe).
pub struct HostChild {
    child: Option<Child>,
    pid: u32,
    lines: Option<Receiver<String>>,
    stdout: Vec<u8>,
    stderr: Option<Receiver<Vec<u8>>>,
}

impl HostChild {
    fn spawn(cmd: &mut Command) -> std::io::Result<Self> {
        let mut child = cmd.spawn()?;
        let lines = child.stdout.take().map(|out| {
            let (tx, rx) = mpsc::channel();
            std::thread::spawn(move || {
                let mut out = BufReader::new(out);
                let mut line = Vec::new();
                while out.read_until(b'\n', &mut line).is_ok_and(|n| n > 0) {
                    if tx
                        .send(String::from_utf8_lossy(&line).into_owned())
                        .is_err()
                    {
                        break;
                    }
                    line.clear();
                }
            });
            rx
        });
        let stderr = child.stderr.take().map(|mut err| {
            let (tx, rx) = mpsc::channel();
            std::thread::spawn(move || {
                let mut all = Vec::new();
                let _ = err.read_to_end(&mut all);
                let _ = tx.send(all);
            });
            rx
        });
        Ok(Self {
            pid: child.id(),
            child: Some(child),
            lines,
            stdout: Vec::new(),
            stderr,
        })
    }

    /// The child's pid (and process group id).
    pub fn id(&self) -> u32 {
        self.pid
    }

    /// The child, e.g. to signal it or `try_wait`.
    pub fn child(&mut self) -> &mut Child {
        self.child
            .as_mut()
            .expect("the child is there until the guard ends")
    }

    /// Reads stdout (which must be piped) until a line contains `needle`; returns that line.
    /// Panics if none does within `within` (the child printed nothing more, or ended).
    pub fn expect_line(&mut self, needle: &str, within: Duration) -> String {
        match self.line_within(needle, within) {
            Ok(line) => line,
            Err(why) => panic!(
                "pid {}: {why}; stdout so far: {}",
                self.pid,
                String::from_utf8_lossy(&self.stdout)
            ),
        }
    }

    fn line_within(&mut self, needle: &str, within: Duration) -> Result<String, String> {
        let deadline = Instant::now() + within;
        let lines = self
            .lines
            .as_ref()
            .ok_or_else(|| "its stdout is not piped".to_string())?;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match lines.recv_timeout(left) {
                Ok(line) => {
                    self.stdout.extend_from_slice(line.as_bytes());
                    if line.contains(needle) {
                        return Ok(line.trim_end().to_string());
                    }
                }
                Err(RecvTimeoutError::Timeout) => {
                    return Err(format!("no line with {needle:?} within {within:?}"))
                }
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(format!("its stdout ended before a line with {needle:?}"))
                }
            }
        }
    }

    /// Waits for the child's end and for its output (what [`HostChild::expect_line`] read
    /// included). Panics if that takes longer than `limit`: the child's group is killed.
    pub fn wait_within(mut self, limit: Duration) -> Output {
        let deadline = Instant::now() + limit;
        let mut child = self
            .child
            .take()
            .expect("the child is there until the guard ends");
        let status: ExitStatus = loop {
            if let Some(s) = child.try_wait().expect("waiting for a child") {
                break s;
            }
            if Instant::now() > deadline {
                kill_group(self.pid);
                let _ = child.kill();
                let _ = child.wait();
                panic!(
                    "pid {} did not end within {limit:?}; stdout so far: {}",
                    self.pid,
                    String::from_utf8_lossy(&self.stdout)
                );
            }
            std::thread::sleep(POLL);
        };
        // A grandchild that outlives the child may hold the pipes open: bounded too.
        if let Some(lines) = self.lines.take() {
            loop {
                let left = deadline.saturating_duration_since(Instant::now());
                match lines.recv_timeout(left) {
                    Ok(line) => self.stdout.extend_from_slice(line.as_bytes()),
                    Err(RecvTimeoutError::Disconnected) => break,
                    Err(RecvTimeoutError::Timeout) => {
                        kill_group(self.pid);
                        panic!(
                            "pid {} ended ({status}) but its stdout stayed open past {limit:?}",
                            self.pid
                        );
                    }
                }
            }
        }
        let stderr = match self.stderr.take() {
            None => Vec::new(),
            Some(rx) => rx
                .recv_timeout(deadline.saturating_duration_since(Instant::now()))
                .unwrap_or_else(|_| {
                    kill_group(self.pid);
                    panic!(
                        "pid {} ended ({status}) but its stderr stayed open past {limit:?}",
                        self.pid
                    )
                }),
        };
        Output {
            status,
            stdout: std::mem::take(&mut self.stdout),
            stderr,
        }
    }
}

impl Drop for HostChild {
    fn drop(&mut self) {
        if let Some(c) = &mut self.child {
            // Not reaped yet, so the group id cannot be anyone else's.
            kill_group(self.pid);
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Sends SIGKILL to the process group `pgid`.
fn kill_group(pgid: u32) {
    // SAFETY: kill has no memory preconditions; a negative pid names a process group.
    unsafe { libc::kill(-(pgid as i32), libc::SIGKILL) };
}

/// In the child, between fork and exec: enters each namespace `(path, CLONE_NEW*, inode)`
/// after checking that the file is that namespace (not a reused pid's), then returns to the
/// working directory (entering a mount namespace moves to its root).
fn enter_namespaces(ns: &[(CString, libc::c_int, u64); 2]) -> std::io::Result<()> {
    let mut cwd = [0 as libc::c_char; libc::PATH_MAX as usize];
    // SAFETY: the buffer is ours and its length is given.
    let have_cwd = unsafe { !libc::getcwd(cwd.as_mut_ptr(), cwd.len()).is_null() };
    let mut fds = [-1; 2];
    for (fd, (path, _, inode)) in fds.iter_mut().zip(ns) {
        // SAFETY: `path` is NUL-terminated; the descriptor is closed at exec.
        *fd = unsafe { libc::open(path.as_ptr(), libc::O_RDONLY | libc::O_CLOEXEC) };
        if *fd < 0 {
            return Err(std::io::Error::last_os_error());
        }
        // SAFETY: `st` is written by fstat on success.
        let mut st: libc::stat = unsafe { std::mem::zeroed() };
        if unsafe { libc::fstat(*fd, &mut st) } != 0 {
            return Err(std::io::Error::last_os_error());
        }
        if st.st_ino != *inode {
            // The holder is gone and its pid taken: not that host's namespace.
            return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
        }
    }
    for (fd, (_, flag, _)) in fds.iter().zip(ns) {
        // SAFETY: a namespace descriptor opened above.
        if unsafe { libc::setns(*fd, *flag) } != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    // SAFETY: `cwd` is NUL-terminated by getcwd.
    if have_cwd && unsafe { libc::chdir(cwd.as_ptr()) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// The inode number of an open namespace file.
fn inode(f: &std::fs::File) -> u64 {
    use std::os::unix::fs::MetadataExt;
    f.metadata().expect("fstat of a namespace file").ino()
}

/// The inode of `/proc/<pid>/ns/<kind>` (`net:[4026531840]`).
fn ns_inode(pid: u32, kind: &str) -> Option<u64> {
    let link = std::fs::read_link(format!("/proc/{pid}/ns/{kind}")).ok()?;
    let text = link.to_str()?;
    text.strip_prefix(&format!("{kind}:["))?
        .strip_suffix(']')?
        .parse()
        .ok()
}

/// The processes in the network namespace `net` or the mount namespace `mnt` (zombies have
/// left theirs), by inode number: meaningful only while something holds those namespaces
/// (a process in them or an open `/proc/<pid>/ns/*` file), since a freed namespace's number
/// is soon another's.
pub fn in_namespaces(net: u64, mnt: u64) -> Vec<u32> {
    let mut found = Vec::new();
    for e in std::fs::read_dir("/proc").expect("/proc").flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        if ns_inode(pid, "net") == Some(net) || ns_inode(pid, "mnt") == Some(mnt) {
            found.push(pid);
        }
    }
    found
}

/// Runs `cmd` in the machine's own namespaces (in a process group of its own, stdin closed,
/// output captured) to its end; panics if it takes longer than `limit` (it is killed).
pub fn output_within(cmd: &mut Command, limit: Duration) -> Output {
    cmd.stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0);
    HostChild::spawn(cmd)
        .unwrap_or_else(|e| panic!("cannot start {cmd:?}: {e}"))
        .wait_within(limit)
}

/// The repository, as a real path (what the holder keeps visible in a host).
fn repo_root() -> PathBuf {
    let r = super::repo();
    r.canonicalize().unwrap_or(r)
}

/// `<target>/asv-hosts/<tag>/`, 0700, made afresh; the folders of test processes that are
/// gone are removed first (their Drop never ran).
fn make_scratch(tag: &str) -> PathBuf {
    let target = Path::new(env!("CARGO_BIN_EXE_asv"))
        .ancestors()
        .nth(2)
        .expect("asv sits in target/<profile>/");
    let real = target
        .canonicalize()
        .unwrap_or_else(|_| target.to_path_buf());
    // Under /tmp only inside the repository, which the holder keeps visible.
    let hidden = real.starts_with("/dev/shm")
        || (real.starts_with("/tmp") && !real.starts_with(repo_root()));
    assert!(
        !hidden,
        "Hosts: the target folder {} is under /dev/shm, or under /tmp outside the \
         repository, which each host has of its own: the hosts would see neither the \
         binaries nor the scratch folder",
        real.display()
    );
    let root = target.join("asv-hosts");
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(&root)
        .unwrap_or_else(|e| panic!("Hosts: {}: {e}", root.display()));
    for e in std::fs::read_dir(&root).into_iter().flatten().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let owner = name.get(..6).and_then(|p| u32::from_str_radix(p, 16).ok());
        if owner.is_some_and(|p| !super::alive(p)) {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
    let dir = root.join(tag);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::DirBuilder::new()
        .mode(0o700)
        .create(&dir)
        .unwrap_or_else(|e| panic!("Hosts: {}: {e}", dir.display()));
    dir
}
