//! `asv simulate` end to end: the log's rows follow from each other by one RK4 step of the
//! SPEC §1 model under the logged command, the metrics follow from the log, and the output is
//! byte-for-byte reproducible.

mod support;

use asv::metrics::axis_metrics;
use asv_controller::{ssa, ControllerKind};
use asv_node::scenario::Scenario;
use asv_plant::{DisturbanceSpec, Plant, PlantOptions, VesselState};
use asv_run_folder::record::LOG_HEADER;
use support::{asv, read_log, repo_file};

fn run(scenario: &str, controller: &str, extra: &[&str]) -> (tempfile::TempDir, support::Log) {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut args = vec![
        "simulate",
        scenario,
        "--controller",
        controller,
        "-q",
        "--out",
        dir.path().to_str().expect("utf-8 path"),
    ];
    args.extend_from_slice(extra);
    let o = asv(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let log = read_log(&dir.path().join("log.csv"));
    (dir, log)
}

#[test]
fn rows_follow_by_one_rk4_step_under_the_logged_command() {
    let scenario = Scenario::load(&repo_file("config/circular.toml")).expect("valid");
    let (_dir, log) = run("config/circular.toml", "pid", &[]);
    assert_eq!(log.header, LOG_HEADER);
    assert_eq!(log.rows.len(), 10_000);
    let first = &log.rows[0];
    assert_eq!(first.get3(["x", "y", "psi"]), [0.0; 3]);
    assert_eq!(first.get3(["u", "v", "r"]), [0.0; 3]);
    for (k, pair) in log.rows.windows(2).enumerate() {
        let (a, b) = (&pair[0], &pair[1]);
        assert_eq!(a.tick, k as u64);
        assert_eq!(a.get("t"), k as f64 * 0.01);
        let state = VesselState::new(a.get3(["x", "y", "psi"]), a.get3(["u", "v", "r"]));
        let mut plant = Plant::new(
            scenario.model().clone(),
            state,
            DisturbanceSpec::None,
            PlantOptions {
                dt: 0.01,
                substeps: 1,
            },
        );
        let next = plant.step(a.get3(["tau_x", "tau_y", "tau_psi"]));
        let eta: [f64; 3] = next.eta.into();
        let nu: [f64; 3] = next.nu.into();
        assert_eq!(eta, b.get3(["x", "y", "psi"]), "row {}", k + 1);
        assert_eq!(nu, b.get3(["u", "v", "r"]), "row {}", k + 1);
    }
}

#[test]
fn columns_are_consistent_with_the_scenario() {
    let scenario = Scenario::load(&repo_file("config/circular.toml")).expect("valid");
    let reference = scenario.reference();
    let (_dir, log) = run("config/circular.toml", "pid", &["--duration", "10"]);
    assert_eq!(log.rows.len(), 1000);
    let nominal = scenario.controller.gains.as_log_order();
    let tau_max = scenario.controller.pid.tau_max;
    for r in &log.rows {
        assert_eq!(r.controller, "pid#1");
        let want = reference.at(r.get("t")).eta;
        assert_eq!(r.get3(["x_ref", "y_ref", "psi_ref"]), want);
        let e = r.get3(["e_x", "e_y", "e_psi"]);
        assert_eq!(e[0], want[0] - r.get("x"));
        assert_eq!(e[1], want[1] - r.get("y"));
        assert_eq!(e[2], ssa(want[2] - r.get("psi")));
        let gains = [
            "kp_x", "ki_x", "kd_x", "kp_y", "ki_y", "kd_y", "kp_psi", "ki_psi", "kd_psi",
        ]
        .map(|n| r.get(n));
        assert_eq!(gains, nominal);
        let tau = r.get3(["tau_x", "tau_y", "tau_psi"]);
        for i in 0..3 {
            assert!(tau[i].abs() <= tau_max[i]);
        }
    }
}

#[test]
fn fuzzy_pid_logs_its_retuned_gains() {
    let (_dir, log) = run("config/lemniscate.toml", "fuzzy-pid", &["--duration", "5"]);
    assert!(log.rows.iter().all(|r| r.controller == "fuzzy-pid#1"));
    let kp: Vec<f64> = log.rows.iter().map(|r| r.get("kp_psi")).collect();
    assert!(kp.iter().all(|v| *v >= 0.0));
    assert!(
        kp.windows(2).any(|w| w[0] != w[1]),
        "Fuzzy-PID gains must vary over the run"
    );
}

#[test]
fn metrics_follow_from_the_log() {
    let (dir, log) = run("config/lemniscate.toml", "fuzzy-pid", &[]);
    let text = std::fs::read_to_string(dir.path().join("metrics.json")).expect("metrics.json");
    let m: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
    assert_eq!(m["scenario"], "lemniscate");
    assert_eq!(m["controller"], "fuzzy-pid");
    assert_eq!(m["ticks"], 10_000);
    assert_eq!(m["duration_s"], 100.0);
    let dt = 0.01;
    for (axis, e, tau) in [
        ("x", "e_x", "tau_x"),
        ("y", "e_y", "tau_y"),
        ("psi", "e_psi", "tau_psi"),
    ] {
        let es: Vec<f64> = log.rows.iter().map(|r| r.get(e)).collect();
        let ts: Vec<f64> = log.rows.iter().map(|r| r.get(tau)).collect();
        let want = axis_metrics(&es, &ts, dt);
        let got = &m[axis];
        for (key, v) in [
            ("rmse", want.rmse),
            ("iae", want.iae),
            ("itae", want.itae),
            ("max_abs", want.max_abs),
            ("final_bias", want.final_bias),
            ("effort", want.effort),
            ("total_variation", want.total_variation),
        ] {
            assert_eq!(got[key].as_f64(), Some(v), "{axis}.{key}");
        }
        // And independently of the library: RMSE and IAE by their definitions.
        let rmse = (es.iter().map(|v| v * v).sum::<f64>() / es.len() as f64).sqrt();
        let iae: f64 = es.iter().map(|v| v.abs() * dt).sum();
        assert!((got["rmse"].as_f64().expect("number") - rmse).abs() < 1e-12);
        assert!((got["iae"].as_f64().expect("number") - iae).abs() < 1e-9);
    }
    let planar: Vec<f64> = log
        .rows
        .iter()
        .map(|r| r.get("e_x").hypot(r.get("e_y")))
        .collect();
    let rmse = (planar.iter().map(|v| v * v).sum::<f64>() / planar.len() as f64).sqrt();
    assert!((m["position"]["rmse"].as_f64().expect("number") - rmse).abs() < 1e-12);
}

#[test]
fn runs_are_byte_for_byte_reproducible() {
    for kind in [ControllerKind::Pid, ControllerKind::FuzzyPid] {
        let (a, _) = run(
            "tests/scenarios/valid/gauss_markov.toml",
            kind.name(),
            &["--duration", "20"],
        );
        let (b, _) = run(
            "tests/scenarios/valid/gauss_markov.toml",
            kind.name(),
            &["--duration", "20"],
        );
        for f in ["log.csv", "metrics.json"] {
            let x = std::fs::read(a.path().join(f)).expect("first run's file");
            let y = std::fs::read(b.path().join(f)).expect("second run's file");
            assert!(x == y, "{kind} {f} differs between two runs");
        }
    }
}

#[test]
fn default_output_folder_is_created_under_runs() {
    let work = tempfile::tempdir().expect("temp dir");
    let o = support::asv_command()
        .args([
            "simulate",
            repo_file("config/circular.toml").to_str().expect("utf-8"),
            "--duration",
            "1",
        ])
        .current_dir(work.path())
        .output()
        .expect("asv starts");
    assert!(o.status.success());
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("RMSE [e]") && stdout.contains("rad; N·m"),
        "{stdout}"
    );
    let runs: Vec<_> = std::fs::read_dir(work.path().join("runs"))
        .expect("runs/ created")
        .map(|e| e.expect("entry").path())
        .filter(|p| !p.is_symlink())
        .collect();
    assert_eq!(runs.len(), 1, "one folder beside runs/latest");
    let dir = &runs[0];
    assert!(dir.join("log.csv").is_file() && dir.join("metrics.json").is_file());
}

#[test]
fn a_swap_shows_in_the_controller_timeline_of_metrics_and_table() {
    let dir = tempfile::tempdir().expect("temp dir");
    let o = asv(&[
        "simulate",
        "config/circular.toml",
        "--controller",
        "pid",
        "--duration",
        "6",
        "--swap-at",
        "3.11=fuzzy-pid",
        "--out",
        dir.path().to_str().expect("utf-8 path"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.starts_with("circular / pid → fuzzy-pid at tick 311: 600 ticks, 6 s\n"),
        "{stdout}"
    );
    let text = std::fs::read_to_string(dir.path().join("metrics.json")).expect("metrics.json");
    let m: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
    assert_eq!(m["controller"], "pid → fuzzy-pid at tick 311");
    assert_eq!(
        m["controller_timeline"],
        serde_json::json!([
            {"tick": 0, "controller": "pid#1"},
            {"tick": 311, "controller": "fuzzy-pid#2"},
        ])
    );
    assert_eq!(m["complete"], true);
    // The log holds the same truth.
    let log = read_log(&dir.path().join("log.csv"));
    assert_eq!(log.rows[310].controller, "pid#1");
    assert_eq!(log.rows[311].controller, "fuzzy-pid#2");
}
