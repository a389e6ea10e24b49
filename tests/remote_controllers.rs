//! Users' controllers ashore, unchanged: `asv join --controller-bin` runs the Rust example
//! (`examples/fl-controller`) and the Python PID (`examples/python/pid_controller.py`) beside
//! the shore's bridge, attached to the shore's own iceoryx2 exactly as they attach locally.
//! In lockstep with `--wait-for-join`, a run commanded from ashore logs, byte for byte, what
//! the same controller logs when `asv run --lockstep --controller-bin` runs it on board.

mod support;

use std::path::Path;
use std::process::{Command, Stdio};

use asv_testkit::python;
use support::{asv_command, repo, timing, KillOnDrop, Running};

const SECONDS: &str = "10";

/// A port nobody listens on now.
fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("a free port");
    l.local_addr().expect("its address").port()
}

/// `asv ARGS` from the repository root, with the Python environment (harmless for Rust).
fn asv_py() -> Command {
    let mut c = asv_command();
    c.current_dir(repo())
        .env_remove("RUST_LOG")
        .stdin(Stdio::null())
        .envs(python::env());
    c
}

/// `asv run --lockstep --controller-bin BIN` on board: its log.csv.
fn on_board(dir: &Path, bin: &str) -> Vec<u8> {
    let out = dir.join("local");
    let o = asv_py()
        .args(["run", "config/circular.toml", "--lockstep", "-q"])
        .args(["--duration", SECONDS, "--controller-bin", bin, "--out"])
        .arg(&out)
        .output()
        .expect("asv run starts");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read(out.join("log.csv")).expect("log.csv")
}

/// The same run with `--remote --wait-for-join`, commanded from tick 0 by `asv join
/// --controller-bin BIN --name NAME` over loopback Zenoh: its log.csv.
fn ashore(dir: &Path, bin: &str, name: &str) -> Vec<u8> {
    let out = dir.join("remote");
    let port = free_port();
    let listen = format!("listen=tcp/127.0.0.1:{port}");
    let o = out.to_str().expect("utf-8");
    let run = Running::start(&[
        "config/circular.toml",
        "--lockstep",
        "--wait-for-join",
        "--duration",
        SECONDS,
        "--out",
        o,
        "--remote",
        &listen,
    ]);
    let log = std::fs::File::create(dir.join("join.err")).expect("join log");
    let child = asv_py()
        .args([
            "join",
            &format!("tcp/127.0.0.1:{port}"),
            "--run",
            &run.prefix,
        ])
        .args(["--controller-bin", bin, "--name", name])
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .expect("asv join starts");
    let joined = KillOnDrop(Some(child), Vec::new());
    let done = run.finish();
    let join_err = std::fs::read_to_string(dir.join("join.err")).unwrap_or_default();
    assert_eq!(
        done.status.code(),
        Some(0),
        "{}\nasv join: {join_err}",
        String::from_utf8_lossy(&done.stderr)
    );
    drop(joined);
    let t = timing(&out);
    assert_eq!(t["lost_samples"], 0, "{t}");
    assert_eq!(t["deadline_misses"], 0, "{t}");
    std::fs::read(out.join("log.csv")).expect("log.csv")
}

fn assert_same_bytes(remote: &[u8], local: &[u8], what: &str) {
    let lines = |b: &[u8]| b.iter().filter(|&&c| c == b'\n').count();
    assert_eq!(lines(remote), lines(local), "{what}: rows");
    assert_eq!(lines(local), 1001, "{what}: a header and every tick");
    let first = remote.iter().zip(local).position(|(a, b)| a != b);
    assert!(
        remote == local,
        "{what}: log.csv ashore differs from on board at byte {first:?}"
    );
}

/// The Rust example, a binary the user built: ashore it commands what it commands on board.
#[test]
fn the_rust_example_controller_ashore_logs_what_it_logs_on_board() {
    let dir = tempfile::tempdir().expect("temp dir");
    let bin = support::process_binaries().join("asv-fl-controller");
    let bin = bin.to_str().expect("utf-8");
    let local = on_board(dir.path(), bin);
    let remote = ashore(dir.path(), bin, "feedback-linearization");
    assert_same_bytes(&remote, &local, "asv-fl-controller");
}

/// The Python PID, a script run by the user's interpreter: the same, bit for bit.
#[test]
fn the_python_controller_ashore_logs_what_it_logs_on_board() {
    let dir = tempfile::tempdir().expect("temp dir");
    let script = "examples/python/pid_controller.py";
    let local = on_board(dir.path(), script);
    let remote = ashore(dir.path(), script, "py-pid");
    assert_same_bytes(&remote, &local, "pid_controller.py");
}
