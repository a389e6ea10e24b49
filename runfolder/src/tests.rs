use super::replay_json::ReplayJson;
use super::replay_json::ReplaySummary;
use super::summary_json::Summary;
use super::summary_json::SummaryJson;
use super::tune_json::TuneJson;
use super::tune_json::{TuneResult, TunedParam};

fn private_dir() -> tempfile::TempDir {
    tempfile::tempdir().expect("temp dir")
}

fn replay() -> ReplayJson {
    ReplayJson {
        source: "runs/latest".into(),
        summary: ReplaySummary {
            ticks: 10_000,
            identical_ticks: 9_998,
            first_difference: Some(17),
            max_abs_difference: [1e-12, 0.0, 2.5e-300],
            rms_difference: [3e-13, 0.0, 1e-301],
            recorded: "pid#1 → fuzzy-pid#2".into(),
            replayed: "pid#1".into(),
        },
        tolerance: Some(1e-9),
    }
}

#[test]
fn each_summary_file_reads_back_what_it_wrote() {
    let dir = private_dir();
    let r = replay();
    r.write(dir.path()).expect("written");
    assert_eq!(ReplayJson::read(dir.path()), Ok(r));
    let s = SummaryJson {
        name: "seeds".into(),
        runs: 40,
        wall_time_s: 1.25,
        threads: 2,
        summary: Summary {
            groups: Vec::new(),
            differences: Vec::new(),
        },
    };
    s.write(dir.path()).expect("written");
    assert_eq!(SummaryJson::read(dir.path()), Ok(s));
    let t = TuneJson {
        result: TuneResult {
            controller: "pid".into(),
            parameters: vec![TunedParam {
                name: "controller.gains.kp[0]".into(),
                start: 100.0,
                tuned: 123.456,
            }],
            start_cost: 2.0,
            best_cost: 1.0,
            trajectories: Vec::new(),
            evaluations: 60,
            particles: 12,
            iterations: 4,
            seed: 7,
        },
        lambda_total_variation: 0.01,
        mu_saturation: 0.1,
        wall_time_s: 3.0,
        evaluations_per_s: 20.0,
        threads: 2,
    };
    t.write(dir.path()).expect("written");
    assert_eq!(TuneJson::read(dir.path()), Ok(t));
}

/// A replay whose side was not a number has an infinite `max |Δτ|`, which JSON writes as
/// `null`: the folder still reads back what it wrote.
#[test]
fn an_infinite_difference_reads_back_as_infinite() {
    let dir = private_dir();
    let mut r = replay();
    r.summary.max_abs_difference = [f64::INFINITY, 0.5, f64::INFINITY];
    r.write(dir.path()).expect("written");
    let text = std::fs::read_to_string(dir.path().join("replay.json")).expect("replay.json");
    assert!(text.contains("null"), "{text}");
    assert_eq!(ReplayJson::read(dir.path()), Ok(r));
}

#[test]
fn a_summary_file_is_read_only_as_a_bounded_regular_file() {
    let dir = private_dir();
    let elsewhere = private_dir();
    replay().write(elsewhere.path()).expect("written");
    std::os::unix::fs::symlink(
        elsewhere.path().join("replay.json"),
        dir.path().join("replay.json"),
    )
    .expect("symlink");
    let e = ReplayJson::read(dir.path()).expect_err("a symlink is refused");
    assert!(e.contains("replay.json"), "{e}");
    let big = private_dir();
    std::fs::write(
        big.path().join("summary.json"),
        vec![b' '; (super::json::MAX_SUMMARY_BYTES + 1) as usize],
    )
    .expect("written");
    let e = SummaryJson::read(big.path()).expect_err("too large");
    assert!(e.contains("summary.json"), "{e}");
    std::fs::write(big.path().join("tune.json"), b"{\"controller\": 3}").expect("written");
    let e = TuneJson::read(big.path()).expect_err("not a tune.json");
    assert!(
        e.starts_with(&format!("{}", big.path().join("tune.json").display())),
        "{e}"
    );
}

/// The formats stay a leaf that any tool can read a folder with: no iceoryx2 (nor the crates
/// that bring it), no plotting, no command line among this crate's dependencies.
#[test]
fn the_formats_depend_on_no_transport_plotting_or_command_line() {
    let manifest = include_str!("../Cargo.toml");
    let deps = manifest
        .split("[dependencies]")
        .nth(1)
        .expect("a [dependencies] table")
        .split("\n[")
        .next()
        .expect("its lines");
    for banned in [
        "iceoryx2", "asv-ipc", "asv-node", "zenoh", "plotters", "png", "clap",
    ] {
        let named = deps
            .lines()
            .any(|l| l.split(['=', '.', ' ']).next() == Some(banned));
        assert!(!named, "asv-run-folder depends on {banned}");
    }
    assert!(deps.lines().any(|l| l.starts_with("mcap")), "{deps}");
}
