//! The process refuses a scenario its law cannot run on before it opens anything: exit 2 and
//! `file: key: reason` on stderr.

mod support;

use std::process::Command;

use support::CIRCULAR;

/// Runs the binary on `text` as its scenario; returns the exit code, stderr and the path.
fn run_on(text: &str) -> (Option<i32>, String, String) {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let path = dir.path().join("scenario.toml");
    std::fs::write(&path, text).expect("the scenario is written");
    let out = Command::new(env!("CARGO_BIN_EXE_asv-fl-controller"))
        .args(["--prefix", "asv_fl_refusal_test", "--scenario"])
        .arg(&path)
        .output()
        .expect("the binary runs");
    let stderr = String::from_utf8(out.stderr).expect("UTF-8");
    (out.status.code(), stderr, path.display().to_string())
}

#[test]
fn a_scenario_without_the_table_is_refused() {
    let at = CIRCULAR
        .find("\n[external.feedback-linearization]\n")
        .expect("the shipped scenario has the table");
    let (code, stderr, path) = run_on(&CIRCULAR[..at + 1]);
    assert_eq!(code, Some(2), "{stderr}");
    assert_eq!(
        stderr.trim_end(),
        format!("asv-fl-controller: error: {path}: external.feedback-linearization: missing table")
    );
}
