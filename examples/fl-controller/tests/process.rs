//! The process refuses a scenario its law cannot run on before it opens anything: exit 2 and
//! `file: key: reason` on stderr.

mod support;

use std::io::Write;
use std::os::unix::fs::OpenOptionsExt;
use std::process::Command;

use support::CIRCULAR;

/// The shipped circular scenario with `from` (which must occur once) replaced by `to`.
fn edited(from: &str, to: &str) -> String {
    assert_eq!(CIRCULAR.matches(from).count(), 1, "{from}");
    CIRCULAR.replace(from, to)
}

/// Runs the binary on `text` as its scenario and expects exit 2 with `file: {want}`.
fn refused(text: &str, want: &str) {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let path = dir.path().join("scenario.toml");
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(&path)
        .expect("the scenario is created");
    file.write_all(text.as_bytes())
        .expect("the scenario is written");
    let out = Command::new(env!("CARGO_BIN_EXE_asv-fl-controller"))
        .args(["--prefix", "asv_fl_refusal_test", "--scenario"])
        .arg(&path)
        .output()
        .expect("the binary runs");
    let stderr = String::from_utf8(out.stderr).expect("UTF-8");
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert_eq!(
        stderr.trim_end(),
        format!("asv-fl-controller: error: {}: {want}", path.display())
    );
}

#[test]
fn a_negative_gain_is_refused() {
    refused(
        &edited("kp = [4.0, 4.0, 9.0]", "kp = [4.0, -1, 9.0]"),
        "external.feedback-linearization.kp[1]: must not be negative, got -1",
    );
}

#[test]
fn an_unstable_integral_gain_is_refused() {
    refused(
        &edited("ki = [0.0, 0.0, 0.0]", "ki = [0.0, 0.0, 60.0]"),
        "external.feedback-linearization.ki[2]: must be below kp[2]·kd[2] = 54 for stable error dynamics, got 60",
    );
}

#[test]
fn an_unknown_key_is_refused() {
    refused(
        &edited("kd = [4.0, 4.0, 6.0]", "kd = [4.0, 4.0, 6.0]\nkdd = 1.0"),
        "external.feedback-linearization.kdd: unknown key; expected one of \"kp\", \"kd\", \"ki\", \"bumpless_time_constant\"",
    );
}

#[test]
fn a_scenario_without_the_table_is_refused() {
    let at = CIRCULAR
        .find("\n[external.feedback-linearization]\n")
        .expect("the shipped scenario has the table");
    refused(
        &CIRCULAR[..at + 1],
        "external.feedback-linearization: missing table; the feedback-linearization controller reads its settings from it",
    );
}
