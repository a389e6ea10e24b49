use super::replay_json::ReplayJson;
use super::summary_json::SummaryJson;
use super::tune_json::TuneJson;
use crate::offline::replay::ReplaySummary;
use crate::offline::study::Summary;
use crate::offline::tune::{TuneResult, TunedParam};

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
