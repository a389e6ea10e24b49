//! Every scenario file is validated before anything runs: each invalid fixture in
//! tests/scenarios/invalid is refused with exit code 2 and exactly the message listed in
//! expected.tsv (file, key, reason); every valid one and every shipped config loads and runs.

mod support;

use asv_node::scenario::Scenario;
use support::{asv, repo_file};

/// Words of serde and Rust that must never reach a user: messages speak of keys, tables,
/// numbers and strings, as the scenario file does.
const SERDE_JARGON: &[&str] = &[
    "File",
    "variant",
    "struct",
    "enum",
    "invalid type",
    "invalid value",
    "invalid length",
    "field",
    "sequence",
    "map",
    "identifier",
    "f64",
    "u32",
    "u64",
    "i64",
    "usize",
    "unit",
    "Trajectory",
    "Disturbance",
    "Controller",
    "Term",
];

fn expected() -> Vec<(String, String)> {
    let text = std::fs::read_to_string(repo_file("tests/scenarios/invalid/expected.tsv"))
        .expect("expected.tsv present");
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let (f, m) = l.split_once('\t').expect("file<TAB>message");
            (f.to_string(), m.to_string())
        })
        .collect()
}

#[test]
fn every_invalid_file_has_an_expectation() {
    let listed: Vec<String> = expected().into_iter().map(|(f, _)| f).collect();
    let mut on_disk: Vec<String> = std::fs::read_dir(repo_file("tests/scenarios/invalid"))
        .expect("invalid/ folder")
        .filter_map(|e| {
            let name = e.ok()?.file_name().into_string().ok()?;
            name.ends_with(".toml").then_some(name)
        })
        .collect();
    on_disk.sort();
    let mut sorted = listed.clone();
    sorted.sort();
    assert_eq!(on_disk, sorted);
    assert!(on_disk.len() >= 20);
}

#[test]
fn invalid_files_are_refused_with_exit_2_and_a_message_naming_the_key() {
    for (file, message) in expected() {
        let rel = format!("tests/scenarios/invalid/{file}");
        // In process: the typed error carries the same text.
        let err = Scenario::load(&repo_file(&rel)).expect_err(&file);
        assert_eq!(
            err.to_string(),
            format!("{}: {message}", repo_file(&rel).display())
        );
        assert!(!err.key.is_empty() && !err.reason.is_empty());
        for jargon in SERDE_JARGON {
            assert!(
                !message.contains(jargon),
                "{file}: {jargon:?} is not the scenario's words: {message}"
            );
        }
        // Through the binary: exit 2, one line, nothing written.
        let out_dir = tempfile::tempdir().expect("temp dir");
        let out = out_dir.path().join("run");
        let o = asv(&["simulate", &rel, "--out", out.to_str().expect("utf-8 path")]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{file}: {stderr}");
        assert_eq!(stderr, format!("error: {rel}: {message}\n"), "{file}");
        assert!(
            !out.exists(),
            "{file}: nothing may be written for a refused scenario"
        );
    }
}

#[test]
fn valid_files_and_shipped_configs_load_and_run() {
    let mut files: Vec<String> = Vec::new();
    for dir in ["tests/scenarios/valid", "config"] {
        for e in std::fs::read_dir(repo_file(dir)).expect("folder") {
            let name = e.expect("entry").file_name().into_string().expect("utf-8");
            if name.ends_with(".toml") {
                files.push(format!("{dir}/{name}"));
            }
        }
    }
    assert!(files.len() >= 9, "{files:?}");
    for rel in files {
        let s = Scenario::load(&repo_file(&rel)).unwrap_or_else(|e| panic!("{e}"));
        assert!(s.ticks() > 0);
        let dir = tempfile::tempdir().expect("temp dir");
        let o = asv(&[
            "simulate",
            &rel,
            "--duration",
            "2",
            "-q",
            "--out",
            dir.path().to_str().expect("utf-8 path"),
        ]);
        assert!(
            o.status.success(),
            "{rel}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let log = support::read_log(&dir.path().join("log.csv"));
        assert_eq!(log.rows.len(), 200, "{rel}");
        // read_log refuses a non-finite field, naming it: a diverging run fails above.
    }
}

#[test]
fn bad_arguments_exit_2() {
    let cases: &[&[&str]] = &[
        &["simulate"],
        &["simulate", "config/circular.toml", "--controller", "lqr"],
        &["simulate", "config/circular.toml", "--duration", "-1"],
        &["simulate", "config/circular.toml", "--duration", "nan"],
        &["simulate", "config/circular.toml", "--duration", "abc"],
        &["simulate", "config/no-such-file.toml"],
        &["frobnicate"],
    ];
    for args in cases {
        let o = asv(args);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
    let o = asv(&["simulate", "config/circular.toml", "--duration", "-1"]);
    assert_eq!(
        String::from_utf8_lossy(&o.stderr),
        "error: config/circular.toml: --duration: must be a finite number of seconds of at least one tick (0.01 s), got -1\n"
    );
}
