//! `asv study` end to end: one row per run, the summary follows from the CSV, the same spec
//! gives the same bytes, and bad specs are refused with `file: key: reason`, exit 2.

mod support;

use std::fs;
use std::path::Path;
use std::process::Output;

use support::repo_file;

fn asv_in(cwd: &Path, args: &[&str]) -> Output {
    support::asv_command()
        .args(args)
        .current_dir(cwd)
        .env_remove("RUST_LOG")
        .output()
        .expect("asv starts")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A spec over the shipped paths, 5 s each, three seeds of the random cases.
fn spec(extra_case: &str) -> String {
    let config = repo_file("config");
    let c = config.display();
    format!(
        "name = \"small\"\nseeds = 3\nseed = 40\nduration = 5.0\n\
         scenarios = [\"{c}/circular.toml\", {{ file = \"{c}/lemniscate.toml\", label = \"eight\" }}]\n\
         [[case]]\nname = \"calm\"\ndisturbance = {{ kind = \"none\" }}\n\
         [[case]]\nname = \"wind\"\ndisturbance = {{ kind = \"gauss-markov\", time_constant = [5.0, 5.0, 5.0], sigma = [1.0, 1.0, 0.1], seed = 0 }}\n\
         [[case]]\nname = \"waves\"\ndisturbance = {{ kind = \"waves\", hs = 0.3, tp = 3.0, gain = [8.0, 8.0, 0.8], seed = 0 }}\n{extra_case}"
    )
}

#[test]
fn one_row_per_run_the_summary_follows_and_the_same_spec_gives_the_same_bytes() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let path = tmp.path().join("small.toml");
    fs::write(&path, spec("")).expect("the spec");
    let run = |out: &str| {
        let o = asv_in(tmp.path(), &["study", "small.toml", "-q", "--out", out]);
        assert!(o.status.success(), "{}", stderr(&o));
        tmp.path().join(out)
    };
    let (a, b) = (run("a"), run("b"));
    let csv = fs::read_to_string(a.join("study.csv")).expect("study.csv");
    assert_eq!(
        csv,
        fs::read_to_string(b.join("study.csv")).expect("study.csv")
    );
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], asv::offline::study::STUDY_HEADER);
    // 2 paths × 2 laws × (calm once + 3 wind seeds + 3 wave seeds).
    assert_eq!(lines.len() - 1, 2 * 2 * 7);
    let rows: Vec<Vec<&str>> = lines[1..].iter().map(|l| l.split(',').collect()).collect();
    assert!(rows.iter().any(|r| r[0] == "eight" && r[1] == "lemniscate"));
    let seeds: Vec<&str> = rows
        .iter()
        .filter(|r| r[3] == "wind")
        .map(|r| r[4])
        .collect();
    assert!(
        ["40", "41", "42"].iter().all(|s| seeds.contains(s)),
        "{seeds:?}"
    );
    assert!(rows
        .iter()
        .filter(|r| r[3] == "calm")
        .all(|r| r[4].is_empty()));
    // The summary's means and paired differences, recomputed from the CSV.
    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(a.join("summary.json")).expect("summary"))
            .expect("JSON");
    assert_eq!(summary["runs"], 28);
    let value = |label: &str, case: &str, ctl: &str, seed: &str| -> f64 {
        rows.iter()
            .find(|r| r[0] == label && r[3] == case && r[2] == ctl && r[4] == seed)
            .map(|r| r[9].parse().expect("psi_rmse"))
            .expect("the row")
    };
    let pid: Vec<f64> = ["40", "41", "42"]
        .iter()
        .map(|s| value("eight", "waves", "pid", s))
        .collect();
    let fuzzy: Vec<f64> = ["40", "41", "42"]
        .iter()
        .map(|s| value("eight", "waves", "fuzzy-pid", s))
        .collect();
    let group = |list: &str, ctl: &str| -> serde_json::Value {
        summary[list]
            .as_array()
            .expect("groups")
            .iter()
            .find(|g| g["label"] == "eight" && g["case"] == "waves" && g["controller"] == ctl)
            .expect("the group")["metrics"]["psi_rmse"]
            .clone()
    };
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert_eq!(group("groups", "pid")["mean"].as_f64(), Some(mean(&pid)));
    assert_eq!(group("groups", "pid")["n"], 3);
    let d: Vec<f64> = fuzzy.iter().zip(&pid).map(|(f, p)| f - p).collect();
    let diff = group("differences", "fuzzy-pid − pid");
    assert_eq!(diff["mean"].as_f64(), Some(mean(&d)));
    let sd = (d.iter().map(|x| (x - mean(&d)).powi(2)).sum::<f64>() / 2.0).sqrt();
    let hw = diff["half_width"].as_f64().expect("an interval");
    assert!(
        (hw - 4.303 * sd / 3f64.sqrt()).abs() <= 1e-12 * hw.max(1.0),
        "{hw}"
    );
    assert!(a.join("run.json").is_file() && a.join("study.toml").is_file());
    // The distributions' figure: a panel per path and axis.
    let svg = fs::read_to_string(a.join("study.svg")).expect("study.svg");
    for caption in ["circular: x RMSE [m]", "eight: ψ RMSE [rad]"] {
        assert!(svg.contains(caption), "no `{caption}` in study.svg");
    }
    assert!(fs::metadata(a.join("study.png")).expect("study.png").len() > 1000);
    // --force replaces a study's own files.
    let o = asv_in(
        tmp.path(),
        &["study", "small.toml", "-q", "--force", "--out", "a"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn bad_specs_are_refused_naming_file_and_key() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let cases = [
        (spec("").replace("seeds = 3", "seeds = 0"), "small.toml: seeds: must be 1 to 1000, got 0"),
        (
            format!("controllers = [\"lqr\"]\n{}", spec("")),
            "small.toml: controllers[0]: ",
        ),
        (
            spec("[[case]]\nname = \"storm\"\ndisturbance = { kind = \"waves\", hs = 0.3, tp = 3.0, gamma = 20.0, gain = [1.0, 1.0, 1.0], seed = 0 }\n"),
            "small.toml: case[3].disturbance.gamma: must be 1 to 10",
        ),
        (
            spec("[[case]]\nname = \"calm\"\ndisturbance = { kind = \"none\" }\n"),
            "small.toml: case[3].name: `calm` is used twice",
        ),
        (
            spec("").replace("lemniscate.toml", "missing.toml"),
            "small.toml: scenarios[1]: ",
        ),
    ];
    for (text, want) in cases {
        fs::write(tmp.path().join("small.toml"), &text).expect("the spec");
        let o = asv_in(tmp.path(), &["study", "small.toml", "-q"]);
        assert_eq!(o.status.code(), Some(2), "{want}: {}", stderr(&o));
        assert!(
            stderr(&o).starts_with(&format!("error: {want}")),
            "{want}: {}",
            stderr(&o)
        );
        assert!(
            !tmp.path().join("runs").exists(),
            "nothing written for a refused spec"
        );
    }
}

/// The runs are counted from the spec's sizes before any job is built: a spec of 120,000
/// runs (1000 seeds × 60 random cases × 2 laws) is refused before any is built, in constant
/// memory.
#[test]
fn a_spec_over_the_run_limit_is_refused_at_once() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let c = repo_file("config");
    let mut text = format!(
        "name = \"huge\"\nseeds = 1000\nscenarios = [\"{}/circular.toml\"]\n",
        c.display()
    );
    for i in 0..60 {
        text.push_str(&format!(
            "[[case]]\nname = \"wind{i}\"\ndisturbance = {{ kind = \"gauss-markov\", time_constant = [5.0, 5.0, 5.0], sigma = [1.0, 1.0, 0.1], seed = 0 }}\n"
        ));
    }
    fs::write(tmp.path().join("huge.toml"), &text).expect("the spec");
    // In constant memory: under an address-space limit that 120,000 built jobs (a scenario
    // each) would overflow. (How long it takes is a benchmark's business, not a test's.)
    let mut cmd = support::asv_command();
    cmd.args(["study", "huge.toml", "-q"])
        .current_dir(tmp.path())
        .env_remove("RUST_LOG");
    let limit = libc::rlimit {
        rlim_cur: 256 << 20,
        rlim_max: 256 << 20,
    };
    // SAFETY: setrlimit is async-signal-safe and only reads `limit`, copied into the closure.
    unsafe {
        std::os::unix::process::CommandExt::pre_exec(&mut cmd, move || {
            match libc::setrlimit(libc::RLIMIT_AS, &limit) {
                0 => Ok(()),
                _ => Err(std::io::Error::last_os_error()),
            }
        });
    }
    let o = cmd.output().expect("asv starts");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(
        stderr(&o),
        format!(
            "error: huge.toml: runs: 120000 runs exceed the limit of {}\n",
            asv::offline::study::MAX_RUNS
        )
    );
    assert!(!tmp.path().join("runs").exists(), "nothing written");
}
