//! The user-facing `asv report`, `asv compare` and `asv bench` commands end to end: their
//! files are produced and agree with the runs they describe.

mod support;

use support::asv;

fn json(path: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).expect("valid JSON")
}

#[test]
fn report_draws_every_figure_of_a_run() {
    let run = tempfile::tempdir().expect("temp dir");
    let dir = run.path().to_str().expect("utf-8");
    let o = asv(&[
        "simulate",
        "config/lemniscate.toml",
        "--controller",
        "fuzzy-pid",
        "--duration",
        "5",
        "-q",
        "--out",
        dir,
        "--plots",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for fig in ["path", "pose", "errors", "commands", "gains"] {
        for ext in ["svg", "png"] {
            let f = run.path().join("plots").join(format!("{fig}.{ext}"));
            let meta = std::fs::metadata(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            assert!(meta.len() > 1000, "{} is empty", f.display());
        }
        let svg = std::fs::read_to_string(run.path().join("plots").join(format!("{fig}.svg")))
            .expect("svg");
        assert!(svg.trim_start().starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        let png = std::fs::read(run.path().join("plots").join(format!("{fig}.png"))).expect("png");
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    }
    // Bad input: a folder without a log is refused with exit 2.
    let empty = tempfile::tempdir().expect("temp dir");
    let o = asv(&["report", empty.path().to_str().expect("utf-8")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("log.csv"));
}

#[test]
fn compare_matches_the_two_simulations() {
    let out = tempfile::tempdir().expect("temp dir");
    let o = asv(&[
        "compare",
        "config/circular.toml",
        "--duration",
        "20",
        "--out",
        out.path().to_str().expect("utf-8"),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("paper"), "{stdout}");
    let c = json(&out.path().join("compare.json"));
    for (kind, key) in [("pid", "pid"), ("fuzzy-pid", "fuzzy_pid")] {
        let m = json(&out.path().join(kind).join("metrics.json"));
        for axis in ["x", "y", "psi"] {
            assert_eq!(c[axis][key]["rmse"], m[axis]["rmse"], "{kind} {axis}: {c}");
            assert_eq!(c[axis][key]["iae"], m[axis]["iae"], "{kind} {axis}");
        }
    }
    assert!(out.path().join("plots").join("path.svg").is_file());
}

/// The `name` of every entry of a JSON array.
fn names_in(list: &serde_json::Value) -> Vec<&str> {
    list.as_array()
        .expect("an array")
        .iter()
        .map(|r| r["name"].as_str().expect("name"))
        .collect()
}

fn assert_has_all(names: &[&str], wanted: &[&str]) {
    for want in wanted {
        assert!(names.contains(want), "{want} not in {names:?}");
    }
}

#[test]
fn bench_measures_the_loop_and_its_baselines() {
    let out = tempfile::tempdir().expect("temp dir");
    let file = out.path().join("bench.json");
    let o = asv(&[
        "bench",
        "--duration",
        "1",
        "--round-trips",
        "300",
        "--repetitions",
        "1",
        "--command-ticks",
        "1000",
        "--remote",
        "--json",
        file.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let b = json(&file);
    let rows = b["rows"].as_array().expect("rows");
    let names = names_in(&b["rows"]);
    assert_has_all(
        &names,
        &[
            "loop realtime: wake-up lateness",
            "loop realtime: state→cmd",
            "iceoryx2 ping-pong, blocking: RTT",
            "unix-socket ping-pong: RTT",
        ],
    );
    let row = |name: &str| &rows[names.iter().position(|n| *n == name).expect(name)];
    assert!(
        row("loop realtime: state→cmd")["samples"]
            .as_u64()
            .expect("samples")
            > 50
    );
    for r in rows {
        let (p50, p99, max) = (
            r["p50"].as_f64().expect("p50"),
            r["p99"].as_f64().expect("p99"),
            r["max"].as_f64().expect("max"),
        );
        assert!(p50 <= p99 && p99 <= max, "{r}");
    }
    assert_has_all(
        &names_in(&b["ratios"]),
        &[
            "loop realtime state→cmd p99 / iceoryx2 blocking ping-pong p99",
            "loop realtime state→cmd p99 / unix-socket ping-pong every 10000 µs p99",
            "loop lockstep (spin-then-block) ticks/s / 200,000",
            "loop lockstep (blocking) ticks/s / iceoryx2 blocking ping-pong round trips/s",
            "asv run --lockstep (1000 ticks, spawn to exit) ticks/s / 150,000",
            "loop realtime ashore state→cmd p99 / Zenoh ping-pong every 10000 µs p99",
            "loop lockstep ashore ticks/s / Zenoh back-to-back ping-pong round trips/s",
        ],
    );
    // --remote: the loop with its controller ashore over Zenoh, beside Zenoh ping-pongs.
    assert_has_all(
        &names,
        &[
            "loop realtime, ashore over Zenoh: state→cmd",
            "loop lockstep, ashore over Zenoh: state→cmd",
            "Zenoh ping-pong, every 10000 µs: RTT",
            "Zenoh ping-pong: RTT",
        ],
    );
    for name in [
        "loop realtime, ashore over Zenoh: state→cmd",
        "Zenoh ping-pong: RTT",
    ] {
        assert!(row(name)["samples"].as_u64() > Some(0), "{name}");
    }
    let ashore = row("loop lockstep, ashore over Zenoh: state→cmd");
    assert!(ashore["rate_per_s"].as_f64() > Some(0.0), "{ashore}");
    // The whole command ran its 1000 ticks: it has a rate.
    let command = row("asv run --lockstep, whole command, 1000 ticks");
    assert!(command["rate_per_s"].as_f64().expect("a rate") > 0.0);
    // The percentile plot lands beside the JSON.
    let svg = std::fs::read_to_string(out.path().join("bench.svg")).expect("bench.svg");
    assert!(svg.contains("unix-socket"), "the plot names its rows");
    let png = std::fs::read(out.path().join("bench.png")).expect("bench.png");
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
}
