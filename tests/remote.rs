//! `asv run --remote`: the run's services over Zenoh, through the bridge. A third-party
//! client (the `eclipse-zenoh` Python package running `examples/python/zenoh_tap.py`, none
//! of our code) sees every state from where it attaches; without credentials, or with wrong
//! ones, it gets nothing; a listener off loopback without credentials, or credentials open to
//! others, are refused before anything starts. Loopback only, scouting off everywhere.

mod support;

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use support::{asv, read_log, run_files, timing, Running};

/// How long the tap may take: a 5 s run, plus an interpreter's start on a busy host.
const TAP_WITHIN: Duration = Duration::from_secs(60);

/// A port nobody listens on now (bound, read and released).
fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("a free port");
    l.local_addr().expect("its address").port()
}

/// A credentials file (`user:password`), 0600.
fn credentials(dir: &Path, line: &str) -> PathBuf {
    let path = dir.join("zenoh-credentials.txt");
    std::fs::write(&path, format!("{line}\n")).expect("credentials written");
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).expect("chmod");
    path
}

/// The tap on `endpoint` for `run`, with `creds` if any, to its end (killed after
/// [`TAP_WITHIN`]).
fn tap(endpoint: &str, run: &str, creds: Option<&str>) -> Output {
    let python = asv_testkit::python::python();
    let mut cmd = Command::new(python);
    cmd.arg(support::repo_file("examples/python/zenoh_tap.py"))
        .args([endpoint, run])
        .args(creds)
        .envs(asv_testkit::python::env())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let mut child = cmd.spawn().expect("the tap starts");
    let give_up = Instant::now() + TAP_WITHIN;
    while child.try_wait().expect("wait for the tap").is_none() {
        if Instant::now() > give_up {
            let _ = child.kill();
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().expect("the tap's output")
}

/// The `(k, x, y, psi)` lines the tap printed.
fn states(o: &Output) -> Vec<(u64, [f64; 3])> {
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            let n = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok());
            Some((f.first()?.parse().ok()?, [n(1)?, n(2)?, n(3)?]))
        })
        .collect()
}

fn remote_args<'a>(out: &'a Path, endpoint: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec![
        "config/circular.toml",
        "--duration",
        "5",
        "--out",
        out.to_str().expect("utf-8 path"),
        "--remote",
        endpoint,
    ];
    a.extend_from_slice(extra);
    a
}

/// The eclipse-zenoh client sees every state from where it attaches to the run's end, with
/// no gap and the very poses of `log.csv`; the run completes as without it.
#[test]
fn a_zenoh_client_sees_every_state_of_a_remote_enabled_run() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("run");
    let port = free_port();
    let listen = format!("listen=tcp/127.0.0.1:{port}");
    asv_testkit::python::python(); // made before the run: a fresh environment takes a while
    let run = Running::start(&remote_args(&out, &listen, &[]));
    let prefix = run.prefix.clone();
    let o = tap(&format!("tcp/127.0.0.1:{port}"), &prefix, None);
    let seen = states(&o);
    let done = run.finish();
    let err = String::from_utf8_lossy(&done.stderr);
    assert_eq!(done.status.code(), Some(0), "{err}");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(seen.len() >= 300, "only {} states seen", seen.len());
    for w in seen.windows(2) {
        assert_eq!(w[1].0, w[0].0 + 1, "a gap after tick {}", w[0].0);
    }
    let log = read_log(&out.join("log.csv"));
    assert_eq!(
        seen.last().map(|s| s.0),
        Some(log.rows.len() as u64),
        "to the final state"
    );
    for (k, eta) in seen.iter().filter(|(k, _)| (*k as usize) < log.rows.len()) {
        let row = &log.rows[*k as usize];
        assert_eq!(*eta, row.get3(["x", "y", "psi"]), "tick {k}");
    }
    let t = timing(&out);
    let forwarded = t["remote"]["forwarded"]["state"].as_u64().unwrap_or(0);
    assert!(forwarded >= log.rows.len() as u64, "{t}");
    assert_eq!(t["lost_samples"], 0, "{t}");
    assert!(run_files(&prefix).is_empty(), "{:?}", run_files(&prefix));
}

/// With credentials on the listener, a client without them or with wrong ones connects to
/// nothing and sees no state; the right ones see the run.
#[test]
fn without_the_credentials_a_zenoh_client_gets_nothing() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("run");
    let creds = credentials(dir.path(), "vessel:correct-horse");
    let port = free_port();
    let listen = format!("listen=tcp/127.0.0.1:{port}");
    let c = creds.to_str().expect("utf-8 path");
    asv_testkit::python::python();
    let run = Running::start(&remote_args(&out, &listen, &["--credentials", c]));
    let endpoint = format!("tcp/127.0.0.1:{port}");
    for wrong in [None, Some("vessel:wrong"), Some("intruder:correct-horse")] {
        let o = tap(&endpoint, &run.prefix, wrong);
        assert!(!o.status.success(), "{wrong:?} connected");
        assert!(states(&o).is_empty(), "{wrong:?} saw states");
    }
    let o = tap(&endpoint, &run.prefix, Some("vessel:correct-horse"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!states(&o).is_empty(), "the right credentials see the run");
    let done = run.finish();
    assert_eq!(
        done.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    let t = timing(&out);
    assert_eq!(t["remote"]["received"]["command"], 0, "{t}");
}

/// Refused before anything starts (exit 2): a listener off loopback without credentials, a
/// credentials file open to others, and a malformed endpoint.
#[test]
fn unsafe_remote_settings_are_refused_before_the_run() {
    let dir = tempfile::tempdir().expect("temp dir");
    let open = dir.path().join("open.txt");
    std::fs::write(&open, "vessel:pw\n").expect("written");
    std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o644)).expect("chmod");
    let port = free_port();
    let any = format!("listen=tcp/0.0.0.0:{port}");
    let lo = format!("listen=tcp/127.0.0.1:{port}");
    let o_path = open.to_str().expect("utf-8");
    let cases: [(Vec<&str>, &str); 3] = [
        (vec!["--remote", &any], "needs credentials"),
        (vec!["--remote", &lo, "--credentials", o_path], "open.txt"),
        (
            vec!["--remote", "listen=udp/127.0.0.1:1"],
            "only tcp/ADDR:PORT",
        ),
    ];
    for (extra, says) in cases {
        let out = dir.path().join("never");
        let mut args = vec!["run", "config/circular.toml", "--duration", "2", "-q"];
        args.extend(["--out", out.to_str().expect("utf-8")]);
        args.extend(extra.iter().copied());
        let o = asv(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {err}");
        assert!(err.contains(says), "{extra:?}: {err}");
        assert!(!out.exists(), "{extra:?}: nothing written");
    }
}
