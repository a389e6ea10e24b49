//! The two-host harness of tests/support/hosts.rs: host A reaches host B over TCP on the
//! link and nothing else is routed; `/dev/shm` and `/tmp` are each host's own (and so are a
//! loop's shared memory and session registry); a link taken down fails connections within a
//! bounded time and works again once up; teardown, also after a panic, leaves no process, no
//! namespace, no interface and no folder. Needs root (the harness says so otherwise).

mod support;

use std::process::{Command, Output};
use std::time::{Duration, Instant};

use support::hosts::{in_namespaces, output_within, Host, Hosts};

/// How long a look with `ip` may take.
const IP_WITHIN: Duration = Duration::from_secs(20);

/// Any port: each host's network is its own, so parallel tests cannot collide on it.
const PORT: &str = "7447";

/// How long a listener may take to start (an interpreter on a busy host).
const START_WITHIN: Duration = Duration::from_secs(30);

/// How long a connect attempt may take before it counts as failed.
const CONNECT_TIMEOUT: &str = "2";

/// How long a client process may take in all.
const CLIENT_WITHIN: Duration = Duration::from_secs(30);

/// A TCP server on `ADDR PORT`: prints `listening`, then answers each connection's line
/// with `pong <peer address> <line>`; gives up after a minute without a connection.
const SERVER: &str = r#"
import socket, sys
l = socket.socket()
l.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
l.bind((sys.argv[1], int(sys.argv[2])))
l.listen()
l.settimeout(60)
print("listening", flush=True)
while True:
    c, peer = l.accept()
    c.settimeout(10)
    line = c.makefile("rb").readline().decode().strip()
    c.sendall(f"pong {peer[0]} {line}\n".encode())
    c.close()
"#;

/// A TCP client of `ADDR PORT TIMEOUT`: sends `ping`, prints the answer; exit 1 (and the
/// error on stderr) if it cannot connect within TIMEOUT seconds.
const CLIENT: &str = r#"
import socket, sys
try:
    s = socket.create_connection((sys.argv[1], int(sys.argv[2])), timeout=float(sys.argv[3]))
    s.sendall(b"ping\n")
    print(s.makefile("rb").readline().decode().strip())
except OSError as e:
    print(f"{type(e).__name__}: {e}", file=sys.stderr)
    sys.exit(1)
"#;

/// Starts [`SERVER`] in `host` on its link address and waits for it to listen.
fn server(host: &Host) -> support::hosts::HostChild {
    let mut s =
        host.spawn(
            host.command("python3")
                .args(["-c", SERVER, &host.addr().to_string(), PORT]),
        );
    s.expect_line("listening", START_WITHIN);
    s
}

/// Runs [`CLIENT`] in `from` against `to`'s link address.
fn connect(from: &Host, to: &Host) -> Output {
    from.output_within(
        from.command("python3")
            .args(["-c", CLIENT, &to.addr().to_string(), PORT, CONNECT_TIMEOUT]),
        CLIENT_WITHIN,
    )
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).trim().to_string()
}

/// Host A connects to host B's address on the link and B sees A's address; each host has
/// exactly its loopback and its end of the link, and no route but the link's /30.
#[test]
fn host_a_reaches_host_b_over_tcp_on_the_link() {
    let hosts = Hosts::new();
    let _b = server(&hosts.b);
    let o = connect(&hosts.a, &hosts.b);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_eq!(text(&o.stdout), format!("pong {} ping", hosts.a.addr()));
    for h in [&hosts.a, &hosts.b] {
        let links = h.sh("ip -o link show | awk -F': ' '{print $2}'");
        assert!(links.status.success(), "{}", text(&links.stderr));
        let names: Vec<String> = text(&links.stdout)
            .lines()
            .map(|l| l.split('@').next().unwrap_or(l).to_string())
            .collect();
        assert_eq!(names, ["lo", h.iface()], "host {}", h.name());
        let v4 = text(&h.sh("ip -4 route show").stdout);
        let net = format!("10.77.{}.0/30 dev {} ", h.addr().octets()[2], h.iface());
        assert!(
            v4.lines().count() == 1 && v4.starts_with(&net),
            "host {}: only the link's /30: {v4}",
            h.name()
        );
        let all = text(
            &h.sh("ip -4 route show table all; ip -6 route show table all")
                .stdout,
        );
        assert!(!all.contains("default"), "host {}: {all}", h.name());
    }
    // The veth pair never was in the machine's own namespace.
    let shown = output_within(
        Command::new("ip").args(["link", "show", "dev", hosts.a.iface()]),
        IP_WITHIN,
    );
    assert!(!shown.status.success(), "{}", text(&shown.stdout));
}

/// A file in host A's `/dev/shm` or `/tmp` is seen by A's other processes, not by host B
/// nor by the machine; the machine's `/tmp` is not A's; the scratch folder is everyone's.
#[test]
fn dev_shm_and_tmp_are_each_hosts_own() {
    let hosts = Hosts::new();
    let name = format!("asv-hosts-probe-{}", hosts.a.holder_pid());
    let write = hosts.a.sh(&format!(
        "echo a > /dev/shm/{name} && echo a > /tmp/{name} && \
         stat -f -c %T /dev/shm /tmp && stat -c %a /dev/shm /tmp"
    ));
    assert!(write.status.success(), "{}", text(&write.stderr));
    assert_eq!(
        text(&write.stdout).lines().collect::<Vec<_>>(),
        ["tmpfs", "tmpfs", "1777", "1777"]
    );
    let look = format!("cat /dev/shm/{name} /tmp/{name}");
    let in_a = hosts.a.sh(&look);
    assert!(
        in_a.status.success(),
        "a second process of A: {}",
        text(&in_a.stderr)
    );
    assert_eq!(text(&in_a.stdout), "a\na");
    let in_b = hosts.b.sh(&format!("ls /dev/shm /tmp; {look}"));
    assert!(!in_b.status.success(), "B sees A's files");
    // B's are empty, but for the path to the repository when it was cloned under /tmp.
    let repo = support::repo().canonicalize().expect("the repository");
    let top = match repo.strip_prefix("/tmp") {
        Ok(rest) => rest
            .iter()
            .next()
            .map(|c| format!("\n{}", c.to_string_lossy())),
        Err(_) => None,
    };
    let expected = format!("/dev/shm:\n\n/tmp:{}", top.unwrap_or_default());
    assert_eq!(text(&in_b.stdout), expected, "B's are empty");
    for dir in ["/dev/shm", "/tmp"] {
        let real = std::path::Path::new(dir).join(&name);
        assert!(!real.exists(), "{} on the machine", real.display());
    }

    let mine = tempfile::tempdir().expect("a temp dir of the machine's /tmp");
    let seen = hosts
        .a
        .sh(&format!("test -e {}", mine.path().display()))
        .status;
    assert!(!seen.success(), "A sees the machine's /tmp");

    let shared = hosts.scratch().join("from-a");
    let w = hosts.a.sh(&format!("echo shared > {}", shared.display()));
    assert!(w.status.success(), "{}", text(&w.stderr));
    let r = hosts.b.sh(&format!("cat {}", shared.display()));
    assert_eq!(text(&r.stdout), "shared", "{}", text(&r.stderr));
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(hosts.scratch())
        .expect("scratch")
        .permissions()
        .mode();
    assert_eq!(mode & 0o777, 0o700);
}

/// With the link down, a connect fails within a bounded time both ways (A: no route; B: no
/// carrier, a time-out); once up again, it works.
#[test]
fn a_link_taken_down_fails_connections_and_works_again_once_up() {
    let hosts = Hosts::new();
    let _a = server(&hosts.a);
    let _b = server(&hosts.b);
    assert!(connect(&hosts.a, &hosts.b).status.success(), "up at first");

    hosts.set_link(false);
    for (from, to) in [(&hosts.a, &hosts.b), (&hosts.b, &hosts.a)] {
        let t0 = Instant::now();
        let o = connect(from, to);
        let took = t0.elapsed();
        assert!(
            !o.status.success(),
            "{} reached {} over a link that is down: {}",
            from.name(),
            to.name(),
            text(&o.stdout)
        );
        assert!(
            took < Duration::from_secs(15),
            "{took:?}: {}",
            text(&o.stderr)
        );
    }

    hosts.set_link(true);
    let deadline = Instant::now() + Duration::from_secs(20);
    for (from, to) in [(&hosts.a, &hosts.b), (&hosts.b, &hosts.a)] {
        loop {
            let o = connect(from, to);
            if o.status.success() {
                assert_eq!(text(&o.stdout), format!("pong {} ping", from.addr()));
                break;
            }
            assert!(
                Instant::now() < deadline,
                "{} cannot reach {} with the link up again: {}",
                from.name(),
                to.name(),
                text(&o.stderr)
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

/// What a dropped [`Hosts`] leaves behind must be nothing. The test holds host A's network
/// namespace and host B's mount namespace open (a freed namespace's inode number is soon
/// another's): no process may remain in either, and B's network namespace, which nothing
/// holds, must go, taking the veth pair with it, which A's (still held) then shows.
struct Traces {
    holders: Vec<u32>,
    a_net: std::fs::File,
    b_mnt: std::fs::File,
    ifaces: Vec<String>,
    scratch: std::path::PathBuf,
}

impl Traces {
    fn of(hosts: &Hosts) -> Self {
        let (a, b) = (&hosts.a, &hosts.b);
        let open = |h: &Host, kind: &str| {
            std::fs::File::open(format!("/proc/{}/ns/{kind}", h.holder_pid())).expect("ns file")
        };
        let traces = Self {
            holders: vec![a.holder_pid(), b.holder_pid()],
            a_net: open(a, "net"),
            b_mnt: open(b, "mnt"),
            ifaces: vec![a.iface().to_string(), b.iface().to_string()],
            scratch: hosts.scratch().to_path_buf(),
        };
        let o = traces.a_links();
        assert!(text(&o.stdout).contains(a.iface()), "{}", text(&o.stdout));
        traces
    }

    /// `ip -o link show` in host A's network namespace, entered through the test's own
    /// descriptor of it.
    fn a_links(&self) -> Output {
        use std::os::fd::AsRawFd;
        let fd = self.a_net.as_raw_fd();
        output_within(
            Command::new("nsenter")
                .arg(format!("--net=/proc/{}/fd/{fd}", std::process::id()))
                .args(["ip", "-o", "link", "show"]),
            IP_WITHIN,
        )
    }

    fn assert_gone(self) {
        use std::os::unix::fs::MetadataExt;
        for p in &self.holders {
            assert!(!support::alive(*p), "holder {p} still runs");
        }
        let ino = |f: &std::fs::File| f.metadata().expect("fstat").ino();
        let (a_net, b_mnt) = (ino(&self.a_net), ino(&self.b_mnt));
        let left = in_namespaces(a_net, b_mnt);
        assert!(left.is_empty(), "processes {left:?} left in the hosts");
        // The link as A's namespace now has it: B's end went with B's namespace, A's with it.
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            let o = self.a_links();
            assert!(o.status.success(), "{}", text(&o.stderr));
            if !text(&o.stdout).contains(&self.ifaces[0]) {
                break;
            }
            assert!(
                Instant::now() < deadline,
                "the veth pair stays: {}",
                text(&o.stdout)
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        for i in &self.ifaces {
            let shown = output_within(
                Command::new("ip").args(["link", "show", "dev", i]),
                IP_WITHIN,
            );
            assert!(!shown.status.success(), "{i}: {}", text(&shown.stdout));
        }
        assert!(!self.scratch.exists(), "{}", self.scratch.display());
    }
}

/// Starts processes in both hosts that outlive their guards: one forgotten, one a daemon in
/// a session of its own that its parent left behind.
fn leave_processes(hosts: &Hosts) {
    for h in [&hosts.a, &hosts.b] {
        let mut forgotten = h.spawn(h.command("sleep").arg("1000"));
        assert!(forgotten.child().try_wait().expect("wait").is_none());
        let sleeper = forgotten.id();
        std::mem::forget(forgotten);
        let o = h.sh("setsid sleep 1000 </dev/null >/dev/null 2>&1 & echo $!");
        let daemon: u32 = text(&o.stdout).parse().expect("a pid");
        assert!(support::alive(daemon));
        let inside = h.processes();
        for p in [h.holder_pid(), sleeper, daemon] {
            assert!(inside.contains(&p), "{p} not among {inside:?}");
        }
    }
    std::fs::write(hosts.scratch().join("file"), "x").expect("scratch is writable");
}

/// After drop, and after a panic with the hosts alive, the holders, whatever ran in the
/// hosts, the namespaces, the veth pair and the scratch folder are gone.
#[test]
fn teardown_leaves_nothing_also_after_a_panic() {
    let hosts = Hosts::new();
    leave_processes(&hosts);
    for h in [&hosts.a, &hosts.b] {
        let shown = h.output_within(
            h.command("ip").args(["link", "show", "dev", h.iface()]),
            IP_WITHIN,
        );
        assert!(shown.status.success(), "{} in host {}", h.iface(), h.name());
    }
    let traces = Traces::of(&hosts);
    drop(hosts);
    traces.assert_gone();

    let seen = std::sync::Mutex::new(None);
    let panicked = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let hosts = Hosts::new();
        leave_processes(&hosts);
        *seen.lock().unwrap() = Some(Traces::of(&hosts));
        panic!("a test failing with its hosts up");
    }));
    assert!(panicked.is_err());
    seen.lock()
        .unwrap()
        .take()
        .expect("the hosts were made")
        .assert_gone();
}

/// A loop run in host A keeps its shared memory and its session entry there: A's `asv
/// status` lists it, B's and the machine's do not; it ends as anywhere else, its folder
/// in the scratch folder.
#[test]
fn a_loop_in_host_a_is_invisible_to_host_b() {
    let hosts = Hosts::new();
    let out = hosts.scratch().join("run");
    let out_arg = out.to_str().expect("a UTF-8 path");
    let run = hosts
        .a
        .running(&["config/circular.toml", "--duration", "4", "--out", out_arg]);
    let prefix = run.prefix.clone();
    let shm = hosts.a.sh("ls -R /dev/shm");
    assert!(text(&shm.stdout).contains(&prefix), "{}", text(&shm.stdout));
    // No XDG_RUNTIME_DIR in a host: the registry is under its own /tmp.
    let entry = hosts
        .a
        .sh(&format!("test -f /tmp/asv-$(id -u)/{prefix}.json"));
    assert!(entry.status.success(), "A's session entry");
    for o in [hosts.b.asv(&["status"]), support::asv(&["status"])] {
        assert!(!text(&o.stdout).contains(&prefix), "{}", text(&o.stdout));
    }
    let in_b = hosts
        .b
        .sh(&format!("find /dev/shm /tmp -name '*{prefix}*'"));
    assert_eq!(text(&in_b.stdout), "", "the run's files in B");
    assert!(
        support::run_files(&prefix).is_empty(),
        "the machine's /dev/shm"
    );

    let done = run.finish(Duration::from_secs(60));
    assert_eq!(done.status.code(), Some(0), "{}", text(&done.stderr));
    assert!(out.join("log.csv").is_file());
    let left = hosts
        .a
        .sh(&format!("find /dev/shm /tmp -name '*{prefix}*'"));
    assert_eq!(text(&left.stdout), "", "the run's files in A");
}
