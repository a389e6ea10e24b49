//! Per-tick timing as data: `timing.csv` and `histograms/*.hdr` of real `asv run`s agree with
//! the log and with `timing.json` tick by tick, are private, and `asv report` draws them (and
//! refuses a malformed `timing.csv`, naming the line).

mod support;

use std::fs;
use std::os::unix::fs::PermissionsExt;
use std::path::Path;

use asv_run_folder::record::histograms::from_hdr;
use asv_run_folder::record::{TickTiming, Verdict};
use asv_testkit::log::read_timing;
use support::{asv, read_log, run_to_end, timing};

/// `asv run config/circular.toml ARGS` to its end.
fn run(args: &[&str]) -> tempfile::TempDir {
    let mut all = vec!["config/circular.toml"];
    all.extend(args);
    run_to_end(&all)
}

fn mode(p: &Path) -> u32 {
    fs::symlink_metadata(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .permissions()
        .mode()
        & 0o777
}

/// One latency column of `timing.csv`.
type Field = fn(&TickTiming) -> Option<u64>;

/// The figures of `timing.json`'s latency object `stats` (in µs).
fn figures(stats: &serde_json::Value) -> (u64, f64, f64) {
    let f = |k: &str| stats[k].as_f64().unwrap_or_else(|| panic!("{k}: {stats}"));
    (
        stats["samples"].as_u64().expect("samples"),
        f("p50"),
        f("max"),
    )
}

/// Checks `timing.csv` and the histograms of run folder `dir` against its `log.csv` and
/// `timing.json`; returns the rows.
fn check_run_folder(dir: &Path, ticks: u64) -> Vec<TickTiming> {
    let t = timing(dir);
    let rows = read_timing(&dir.join("timing.csv"));
    let log = read_log(&dir.join("log.csv"));
    assert_eq!(t["ticks"], ticks, "{t}");
    assert_eq!(rows.len() as u64, ticks);
    assert_eq!(log.rows.len() as u64, ticks);
    for (i, (r, l)) in rows.iter().zip(&log.rows).enumerate() {
        assert_eq!(
            (r.tick, l.tick),
            (i as u64, i as u64),
            "ticks 0..n in order"
        );
        let epoch = l.controller.rsplit_once('#').expect("NAME#EPOCH").1;
        assert_eq!(
            r.epoch.to_string(),
            epoch,
            "tick {i}: {r:?} vs {}",
            l.controller
        );
    }
    let count = |v: Verdict| rows.iter().filter(|r| r.verdict == v).count() as u64;
    assert_eq!(count(Verdict::DeadlineMiss), t["deadline_misses"], "{t}");
    assert_eq!(count(Verdict::Rejected), t["rejected_commands"], "{t}");
    assert_eq!(count(Verdict::Skipped), t["skipped_ticks"], "{t}");
    let present = |f: Field| rows.iter().filter_map(f).count() as u64;
    let b = &t["breakdown_us"];
    let columns: [(&str, Field, &serde_json::Value); 5] = [
        (
            "wake_lateness",
            |r| r.wake_lateness_ns,
            &t["wake_lateness_us"],
        ),
        ("state_to_cmd", |r| r.state_to_cmd_ns, &t["loop_latency_us"]),
        (
            "state_to_controller",
            |r| r.state_to_controller_ns,
            &b["state_to_controller"],
        ),
        ("compute", |r| r.compute_ns, &b["controller_compute"]),
        (
            "command_to_plant",
            |r| r.command_to_plant_ns,
            &b["command_to_plant"],
        ),
    ];
    let hdr_dir = dir.join("histograms");
    assert_eq!(mode(&hdr_dir), 0o700);
    assert_eq!(mode(&dir.join("timing.csv")), 0o600);
    for (name, column, stats) in columns {
        let (samples, p50, max) = figures(stats);
        assert_eq!(present(column), samples, "{name}: {t}");
        let path = hdr_dir.join(format!("{name}.hdr"));
        assert_eq!(mode(&path), 0o600, "{name}");
        let h = from_hdr(&fs::read(&path).expect("reading the .hdr")).expect("it deserializes");
        assert_eq!(h.len(), samples, "{name}");
        if samples > 0 {
            // timing.json's µs are the histogram's ns / 1000.
            assert_eq!(h.value_at_quantile(0.5) as f64 / 1e3, p50, "{name}");
            assert_eq!(h.max() as f64 / 1e3, max, "{name}");
            let largest = rows.iter().filter_map(column).max().expect("samples");
            assert!(
                h.equivalent(largest, h.max()),
                "{name}: {largest} vs {}",
                h.max()
            );
        }
    }
    rows
}

#[test]
fn a_lockstep_runs_timing_agrees_with_its_log_and_timing_json_tick_by_tick() {
    // A rejected command at tick 150 and a restarted controller: a failsafe verdict and a
    // second epoch, with the restart's failsafe ticks between.
    let out = support::run_to_end_with(
        &["config/circular.toml", "--lockstep", "--duration", "20"],
        Some("nan-at=150"),
    );
    let rows = check_run_folder(out.path(), 2000);
    assert!(
        rows.iter().all(|r| r.wake_lateness_ns.is_none()),
        "lockstep is not paced"
    );
    let rejected: Vec<&TickTiming> = rows
        .iter()
        .filter(|r| r.verdict == Verdict::Rejected)
        .collect();
    assert!(!rejected.is_empty() && rejected.iter().all(|r| r.epoch == 1));
    assert!(rejected
        .iter()
        .all(|r| r.state_to_cmd_ns.is_none() && r.compute_ns.is_none()));
    assert_eq!(
        rows.last().expect("rows").epoch,
        2,
        "the restarted controller ends the run"
    );
    // Every applied tick has all four latencies, since no command sample was lost.
    for r in rows.iter().filter(|r| r.verdict == Verdict::Applied) {
        assert!(
            [
                r.state_to_controller_ns,
                r.compute_ns,
                r.command_to_plant_ns,
                r.state_to_cmd_ns
            ]
            .iter()
            .all(Option::is_some),
            "{r:?}"
        );
    }

    // The report draws the timing figure, from the folder alone.
    let o = asv(&["report", out.path().to_str().expect("utf-8")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["timing.svg", "timing.png"] {
        let p = out.path().join("plots").join(f);
        assert!(fs::metadata(&p).expect(f).len() > 0, "{f}");
        assert_eq!(mode(&p), 0o600, "{f}");
    }

    // A malformed timing.csv is refused, naming the file and line, exit 2, no panic.
    let path = out.path().join("timing.csv");
    let text = fs::read_to_string(&path).expect("timing.csv");
    let mut lines: Vec<&str> = text.lines().collect();
    lines[4] = "3,,,,,12x,applied,1";
    fs::write(&path, lines.join("\n")).expect("spoiling timing.csv");
    let o = asv(&["report", out.path().to_str().expect("utf-8")]);
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    assert_eq!(
        String::from_utf8_lossy(&o.stderr),
        format!(
            "error: {}: line 5: state_to_cmd_ns: `12x` is not a whole number\n",
            path.display()
        )
    );
}

#[test]
fn a_realtime_runs_timing_has_every_ticks_wake_lateness() {
    let out = run(&["--duration", "2"]);
    let rows = check_run_folder(out.path(), 200);
    assert!(rows.iter().all(|r| r.wake_lateness_ns.is_some()));
    assert_eq!(timing(out.path())["command_deadline_us"], 8000.0);
}
