//! `asv` installed alone (`cargo install --path supervisor` puts only it in `~/.cargo/bin`)
//! runs the multi-process loop and the ping-pong baseline by starting itself under the
//! processes' names.

mod support;

use std::fs;
use std::os::unix::fs::PermissionsExt;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::Command;

use support::{read_log, repo_file};

/// Runs `cmd` to its end. A binary just written may still be open for writing in a child
/// another test thread forked meanwhile (until that child execs), and executing it then
/// fails with ETXTBSY (rust-lang/rust#114554): that is retried, briefly.
fn output(cmd: &mut Command) -> std::process::Output {
    for _ in 0..100 {
        match cmd.output() {
            Err(e) if e.raw_os_error() == Some(libc::ETXTBSY) => {
                std::thread::sleep(std::time::Duration::from_millis(20))
            }
            r => return r.expect("asv starts"),
        }
    }
    panic!("asv stayed busy (ETXTBSY) for 2 s")
}

/// A folder holding a copy of `asv` and nothing else.
fn lone_asv(tmp: &Path) -> PathBuf {
    let bin = tmp.join("bin");
    fs::create_dir(&bin).expect("bin folder");
    let asv = bin.join("asv");
    fs::copy(env!("CARGO_BIN_EXE_asv"), &asv).expect("copying asv");
    fs::set_permissions(&asv, fs::Permissions::from_mode(0o700)).expect("chmod");
    asv
}

#[test]
fn a_lone_asv_runs_the_loop_as_its_own_processes() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let asv = lone_asv(tmp.path());
    let out = tmp.path().join("out");
    let o = output(
        Command::new(&asv)
            .arg("run")
            .arg(repo_file("config/circular.toml"))
            .args([
                "--lockstep",
                "--duration",
                "3",
                "--swap-at",
                "1=fuzzy-pid",
                "-q",
                "--out",
            ])
            .arg(&out)
            .current_dir(tmp.path())
            .env_remove("RUST_LOG"),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let log = read_log(&out.join("log.csv"));
    assert_eq!(log.rows.len(), 300);
    assert_eq!(log.rows[150].controller, "fuzzy-pid#2");
    // The same bytes as the in-process loop: the processes were the real ones.
    let sim = tmp.path().join("sim");
    let o = output(
        Command::new(&asv)
            .arg("simulate")
            .arg(repo_file("config/circular.toml"))
            .args(["--duration", "3", "--swap-at", "1=fuzzy-pid", "-q", "--out"])
            .arg(&sim),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        fs::read(out.join("log.csv")).expect("run log"),
        fs::read(sim.join("log.csv")).expect("simulated log")
    );
}

#[test]
fn a_lone_asv_is_the_ping_pong_baseline_under_its_name() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let asv = lone_asv(tmp.path());
    for transport in ["iox-block", "uds"] {
        let o = output(Command::new(&asv).arg0("asv-pingpong").args([
            "--transport",
            transport,
            "--round-trips",
            "200",
            "--warmup",
            "20",
            "--json",
        ]));
        assert!(
            o.status.success(),
            "{transport}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let line = String::from_utf8_lossy(&o.stdout);
        let v: serde_json::Value = serde_json::from_str(line.trim()).expect("one JSON line");
        assert_eq!(v["round_trips"], 200, "{v}");
    }
}
