//! `asv tune` end to end: the same seed gives the same file, the tuned file loads and gives
//! the tuned IAE when simulated, and bad budgets or outputs are refused with exit 2.

mod support;

use std::fs;
use std::path::Path;
use std::process::Output;

use support::repo;

fn asv(args: &[&str]) -> Output {
    support::asv_command()
        .args(args)
        .current_dir(repo())
        .env_remove("RUST_LOG")
        .output()
        .expect("asv starts")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn utf8(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// A short tuning of the PID on the circle and the lemniscate.
fn tune_into(out: &Path, seed: &str) -> Output {
    asv(&[
        "tune",
        "config/circular.toml",
        "--controller",
        "pid",
        "--also",
        "config/lemniscate.toml",
        "--duration",
        "5",
        "--budget",
        "36",
        "--seed",
        seed,
        "--out",
        utf8(out),
    ])
}

#[test]
fn the_same_seed_gives_the_same_file_and_another_seed_another() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let (a, b, c) = (
        tmp.path().join("a.toml"),
        tmp.path().join("b.toml"),
        tmp.path().join("c.toml"),
    );
    for (out, seed) in [(&a, "5"), (&b, "5"), (&c, "6")] {
        let o = tune_into(out, seed);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let read = |p: &Path| fs::read_to_string(p).expect("the tuned file");
    assert_eq!(read(&a), read(&b));
    assert_ne!(read(&a), read(&c));
    assert!(read(&a).starts_with("# Tuned by `asv tune`"));
    // An existing file is replaced only with --force.
    let o = tune_into(&a, "5");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("exists (pass --force to replace it)"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn the_tuned_scenario_simulates_to_the_tuned_iae() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let o = support::asv_command()
        .args([
            "tune",
            "--controller",
            "fuzzy-pid",
            "--duration",
            "5",
            "--budget",
            "24",
            "-q",
        ])
        .arg(repo().join("config/circular.toml"))
        .current_dir(tmp.path())
        .output()
        .expect("asv starts");
    assert!(o.status.success(), "{}", stderr(&o));
    let tuned = tmp.path().join(String::from_utf8_lossy(&o.stdout).trim());
    let dir = tuned.parent().expect("its folder");
    let name = dir.file_name().and_then(|n| n.to_str()).expect("a name");
    assert!(name.ends_with("_tune_circular_fuzzy-pid"), "{name}");
    let json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(dir.join("tune.json")).expect("tune.json"))
            .expect("JSON");
    assert!(
        json["best_cost"].as_f64() < json["start_cost"].as_f64(),
        "{json}"
    );
    assert!(json["evaluations"].as_u64().expect("a count") <= 24);
    let run = tmp.path().join("check");
    let o = asv(&[
        "simulate",
        utf8(&tuned),
        "--duration",
        "5",
        "-q",
        "--out",
        utf8(&run),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let m: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(run.join("metrics.json")).expect("metrics"))
            .expect("JSON");
    assert_eq!(
        m["controller"], "fuzzy-pid",
        "the tuned law is the file's default"
    );
    let iae = &json["trajectories"][0]["tuned_iae"];
    for (i, axis) in ["x", "y", "psi"].iter().enumerate() {
        assert_eq!(m[axis]["iae"], iae[i], "{axis}");
    }
}

#[test]
fn bad_budgets_and_kinds_are_refused_with_exit_2() {
    for (args, want) in [
        (
            vec!["--budget", "5"],
            "--budget: must be 12 to 100000 evaluations, got 5",
        ),
        (
            vec!["--budget", "100001"],
            "--budget: must be 12 to 100000 evaluations, got 100001",
        ),
        (
            vec!["--budget", "-5"],
            "--budget: must be 12 to 100000 evaluations, got -5",
        ),
        (
            vec!["--seed", "-1"],
            "--seed: must be 0 to 18446744073709551615, got -1",
        ),
        (vec!["--duration", "-1"], "duration"),
    ] {
        let mut all = vec!["tune", "config/circular.toml", "--controller", "pid"];
        all.extend(args);
        let o = asv(&all);
        assert_eq!(o.status.code(), Some(2), "{all:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(want), "{all:?}: {}", stderr(&o));
    }
    let o = asv(&["tune", "config/circular.toml", "--controller", "lqr"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}
