//! The report's figures drawn from real runs, and its refusals of bad run folders.

use super::draw::{decades, decimate, tick_label, AxisLabels, PALETTE, TIME_BUCKETS};
use super::figures::Figure;
use super::latency::bench_size;
use super::*;
use crate::metrics;
use crate::output::write_log_file;
use crate::sim::{simulate, SimOptions};
use asv_controller::ControllerKind;
use asv_node::scenario::Scenario;
use asv_run_folder::json::write as write_json;
use asv_run_folder::record::Column;
use std::collections::HashSet;

use asv_run_folder::timing_json::{
    Breakdown, LatencyStats, Memory, Mode, RestartRecord, SwapRecord, Timing,
};

/// A `timing.json` with every field set, as a realtime run with a swap and a restart
/// writes it.
pub(super) fn timing(wake: LatencyStats, lat: LatencyStats) -> Timing {
    Timing {
        mode: Mode::Realtime,
        complete: true,
        ticks: 500,
        deadline_misses: 2,
        lost_samples: 0,
        rejected_commands: 1,
        skipped_ticks: 3,
        skipped_ranges: vec![[100, 102]],
        wake_lateness_us: wake,
        loop_latency_us: lat,
        swaps: vec![SwapRecord {
            tick: 311,
            from: "pid#1".into(),
            to: "fuzzy-pid#2".into(),
            command_jump: 0.1 + 0.2,
            largest_change_before: 0.0,
        }],
        failovers: Vec::new(),
        restarts: vec![RestartRecord {
            tick: 400,
            process: "controller".into(),
            reason: "killed by signal 9".into(),
        }],
        breakdown_us: Breakdown {
            state_to_controller: lat,
            controller_compute: wake,
            command_to_plant: lat,
        },
        memory_kib: Memory {
            plant: 4100,
            controller: 3900,
            reference: 3800,
            supervisor: 9000,
        },
        wall_time_s: 5.000_123,
        command_deadline_us: Some(8_000.0),
        ticks_per_second: 99.997_54,
        rt_priority: Some(80),
        host: Default::default(),
        cpu_percent: Default::default(),
        startup_ms: Default::default(),
        remote: None,
    }
}

pub(super) fn stats(p50: f64) -> LatencyStats {
    LatencyStats {
        samples: 500,
        p50,
        p90: p50 * 1.7,
        p99: p50 * 5.0,
        p999: p50 * 17.0,
        max: p50 * 60.0,
    }
}

const FIGURES: [&str; 5] = ["path", "pose", "errors", "commands", "gains"];

fn scenario() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/circular.toml");
    Scenario::load(&path)
        .expect("the shipped scenario loads")
        .with_duration(5.0)
        .expect("5 s is a valid duration")
}

/// Simulates `kind` and writes its run folder `root/<kind>`, as `asv simulate` does.
fn write_run(root: &Path, s: &Scenario, kind: ControllerKind) -> PathBuf {
    let dir = root.join(kind.name());
    fs::create_dir_all(&dir).expect("creating the run folder");
    let records = simulate(s, &SimOptions::single(kind));
    write_log_file(&dir, &records).expect("writing log.csv");
    let m = metrics::compute(&s.name, &records, s.dt).expect("the run has ticks");
    write_json(&dir.join("metrics.json"), &m).expect("writing metrics.json");
    dir
}

fn both_runs(root: &Path) -> Vec<PathBuf> {
    let s = scenario();
    vec![
        write_run(root, &s, ControllerKind::Pid),
        write_run(root, &s, ControllerKind::FuzzyPid),
    ]
}

fn size_of(name: &str) -> (u32, u32) {
    Figure::ALL
        .into_iter()
        .find(|f| f.name() == name)
        .expect("a known figure")
        .size()
}

/// All text of the SVG's `<text>` elements; panics if the file is not well-formed XML.
fn svg_texts(path: &Path) -> Vec<String> {
    let text = fs::read_to_string(path).expect("reading the SVG");
    let doc = roxmltree::Document::parse(&text)
        .unwrap_or_else(|e| panic!("{} is not XML: {e}", path.display()));
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    doc.descendants()
        .filter(|n| n.tag_name().name() == "text")
        .map(|n| {
            let t: String = n
                .descendants()
                .filter(|d| d.is_text())
                .filter_map(|d| d.text())
                .collect();
            t.trim().to_string()
        })
        .collect()
}

/// Whether a legend entry is `label`, alone or followed by the run's RMSE (path, errors).
fn has_legend(texts: &[String], label: &str) -> bool {
    texts
        .iter()
        .any(|t| t == label || t.starts_with(&format!("{label} — RMSE ")))
}

/// Decodes the PNG; returns its size and its distinct RGB colours.
fn png_colours(path: &Path) -> ((u32, u32), HashSet<[u8; 3]>) {
    let file = fs::File::open(path).expect("opening the PNG");
    let mut reader = png::Decoder::new(file)
        .read_info()
        .unwrap_or_else(|e| panic!("{} is not a PNG: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("decoding the PNG");
    let ch = info.color_type.samples();
    assert!(
        ch >= 3,
        "{}: expected RGB, got {:?}",
        path.display(),
        info.color_type
    );
    let colours = buf[..info.buffer_size()]
        .chunks_exact(ch)
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    ((info.width, info.height), colours)
}

fn expected_files(out: &Path, latency: bool) -> Vec<PathBuf> {
    let mut names: Vec<&str> = FIGURES.to_vec();
    if latency {
        names.push("latency");
    }
    names
        .iter()
        .flat_map(|n| [out.join(format!("{n}.svg")), out.join(format!("{n}.png"))])
        .collect()
}

#[test]
fn one_run_gives_every_figure_as_svg_and_png() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let s = scenario();
    let dir = write_run(tmp.path(), &s, ControllerKind::Pid);
    let out = tmp.path().join("plots");
    let files = report(std::slice::from_ref(&dir), &out).expect("report");
    assert_eq!(
        files,
        expected_files(&out, false),
        "no timing.json: no latency figure"
    );
    for f in &files {
        assert!(f.is_file(), "{} missing", f.display());
        let name = f.file_stem().and_then(|n| n.to_str()).expect("UTF-8 name");
        if f.extension().is_some_and(|e| e == "svg") {
            let texts = svg_texts(f);
            assert!(
                has_legend(&texts, "pid / circular"),
                "{}: no legend",
                f.display()
            );
            assert!(texts.iter().any(|t| t.contains("[s]") || t.contains("[m]")));
        } else {
            let (size, colours) = png_colours(f);
            assert_eq!(size, size_of(name), "{}", f.display());
            assert!(
                colours.len() > 8,
                "{}: {} colours only",
                f.display(),
                colours.len()
            );
            let run = PALETTE[0];
            assert!(
                colours.contains(&[run.0, run.1, run.2]),
                "{}: run not drawn",
                f.display()
            );
        }
    }
}

#[test]
fn two_runs_are_overlaid_with_a_legend_entry_each() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dirs = both_runs(tmp.path());
    let out = tmp.path().join("plots");
    let files = report(&dirs, &out).expect("report");
    assert_eq!(files, expected_files(&out, false));
    for f in &files {
        if f.extension().is_some_and(|e| e == "svg") {
            let texts = svg_texts(f);
            for label in ["pid / circular", "fuzzy-pid / circular"] {
                assert!(has_legend(&texts, label), "{}: no `{label}`", f.display());
            }
        } else {
            let (_, colours) = png_colours(f);
            for c in &PALETTE[..2] {
                assert!(
                    colours.contains(&[c.0, c.1, c.2]),
                    "{}: a run is missing",
                    f.display()
                );
            }
        }
    }
    // The path and pose figures show the (shared) reference once.
    let texts = svg_texts(&out.join("path.svg"));
    assert_eq!(texts.iter().filter(|t| t.contains("reference")).count(), 1);
}

#[test]
fn timing_json_adds_the_latency_figure() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dirs = both_runs(tmp.path());
    let wake = LatencyStats {
        samples: 500,
        p50: 3.5,
        p90: 6.0,
        p99: 20.0,
        p999: 61.0,
        max: 212.0,
    };
    let lat = LatencyStats {
        samples: 500,
        p50: 11.0,
        p90: 15.0,
        p99: 33.0,
        p999: 80.0,
        max: 390.0,
    };
    write_json(&dirs[0].join("timing.json"), &timing(wake, lat)).expect("writing timing.json");
    let out = tmp.path().join("plots");
    let files = report(&dirs, &out).expect("report");
    assert_eq!(files, expected_files(&out, true));
    let texts = svg_texts(&out.join("latency.svg"));
    for t in [
        "p50",
        "p99.9",
        "max",
        "pid / circular",
        "3.50",
        "61.0",
        "390",
    ] {
        assert!(texts.iter().any(|x| x == t), "latency.svg lacks `{t}`");
    }
    // Only the run with timing.json is in the latency legend.
    assert!(!texts.iter().any(|x| x == "fuzzy-pid / circular"));
    let (size, colours) = png_colours(&out.join("latency.png"));
    assert_eq!(size, size_of("latency"));
    assert!(colours.contains(&[PALETTE[0].0, PALETTE[0].1, PALETTE[0].2]));
}

#[test]
fn runs_without_metrics_json_are_labelled_from_the_log() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dirs = both_runs(tmp.path());
    for d in &dirs {
        fs::remove_file(d.join("metrics.json")).expect("removing metrics.json");
    }
    let out = tmp.path().join("plots");
    report(&dirs, &out).expect("report");
    let texts = svg_texts(&out.join("errors.svg"));
    // Folder names `pid` and `fuzzy-pid` stand in for the scenario.
    for label in ["pid / pid", "fuzzy-pid / fuzzy-pid"] {
        assert!(
            texts.iter().any(|t| t == label),
            "no `{label}` in {texts:?}"
        );
    }
}

#[test]
fn the_same_run_twice_gets_distinct_labels() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let s = scenario();
    let a = write_run(&tmp.path().join("a"), &s, ControllerKind::Pid);
    let b = write_run(&tmp.path().join("b"), &s, ControllerKind::Pid);
    let out = tmp.path().join("plots");
    report(&[a.clone(), b.clone()], &out).expect("report");
    let texts = svg_texts(&out.join("pose.svg"));
    for d in [&a, &b] {
        let label = format!("pid / circular ({})", d.display());
        assert!(texts.contains(&label), "no `{label}` in {texts:?}");
    }
}

/// Writes a valid run, then lets `edit` spoil its log.
fn spoiled(edit: impl Fn(&str) -> String) -> (tempfile::TempDir, PathBuf, ReportError) {
    let tmp = tempfile::tempdir().expect("temp dir");
    let s = scenario();
    let dir = write_run(tmp.path(), &s, ControllerKind::Pid);
    let log = dir.join("log.csv");
    let text = fs::read_to_string(&log).expect("reading log.csv");
    fs::write(&log, edit(&text)).expect("writing log.csv");
    let e = report(std::slice::from_ref(&dir), &tmp.path().join("plots"))
        .expect_err("a spoiled log must be refused");
    assert!(e.is_bad_input(), "{e}");
    assert!(
        e.to_string().starts_with(&log.display().to_string()),
        "error does not name {}: {e}",
        log.display()
    );
    (tmp, dir, e)
}

#[test]
fn an_interrupted_run_is_labelled_partial() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let s = scenario();
    let dir = write_run(tmp.path(), &s, ControllerKind::Pid);
    let path = dir.join("metrics.json");
    let text = fs::read_to_string(&path).expect("metrics.json");
    let edited = text.replace("\"complete\": true", "\"complete\": false");
    assert_ne!(text, edited, "metrics.json has a complete flag");
    fs::write(&path, edited).expect("writing metrics.json");
    let out = tmp.path().join("plots");
    report(std::slice::from_ref(&dir), &out).expect("report");
    let texts = svg_texts(&out.join("commands.svg"));
    let label = format!("pid / {} (partial: {} ticks)", s.name, s.ticks());
    assert!(texts.contains(&label), "no `{label}` in {texts:?}");
}

#[test]
fn a_folder_with_only_a_partial_log_is_refused() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let s = scenario();
    let dir = write_run(tmp.path(), &s, ControllerKind::Pid);
    let text = fs::read_to_string(dir.join("log.csv")).expect("log.csv");
    // Cut inside row 8: seven whole rows after the header.
    let cut: usize = text.match_indices('\n').nth(7).expect("rows").0 + 5;
    fs::write(dir.join("log.csv.partial"), &text[..cut]).expect("partial log");
    fs::remove_file(dir.join("log.csv")).expect("removing log.csv");
    let e = report(std::slice::from_ref(&dir), &tmp.path().join("plots"))
        .expect_err("a partial log is not drawn");
    assert!(e.is_bad_input());
    assert_eq!(
        e.to_string(),
        format!(
            "{}: log.csv: partial log of 7 ticks (the run stopped before finishing it)",
            dir.display()
        )
    );
}

#[test]
fn a_missing_log_is_an_error_naming_it() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path().join("no-such-run");
    let e = report(std::slice::from_ref(&dir), &tmp.path().join("plots"))
        .expect_err("a missing log must be refused");
    assert!(matches!(e, ReportError::Read { .. }), "{e:?}");
    assert!(e.is_bad_input());
    assert!(
        e.to_string()
            .contains(&dir.join("log.csv").display().to_string()),
        "{e}"
    );
    assert!(
        !tmp.path().join("plots").exists(),
        "nothing written on bad input"
    );
}

#[test]
fn a_wrong_header_is_an_error_at_line_1() {
    let (_tmp, _, e) = spoiled(|t| t.replacen("tau_y", "tau_v", 1));
    assert!(matches!(e, ReportError::Log { line: 1, .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("column 16 is `tau_v`, expected `tau_y`"),
        "{msg}"
    );
    let (_tmp, _, e) = spoiled(|_| String::new());
    assert!(matches!(e, ReportError::Log { line: 1, .. }), "{e:?}");
}

/// `text` with column `c` of its line `line` (0-based; the header is line 0) set to `value`.
fn set_field(text: &str, line: usize, c: Column, value: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut fields: Vec<&str> = lines[line].split(',').collect();
    fields[c.index()] = value;
    lines[line] = fields.join(",");
    lines.join("\n")
}

#[test]
fn a_non_numeric_field_is_an_error_naming_line_and_column() {
    let (_tmp, _, e) = spoiled(|t| set_field(t, 4, Column::EY, "abc") + "\n");
    let msg = e.to_string();
    assert!(msg.contains("line 5: e_y: `abc` is not a number"), "{msg}");
}

#[test]
fn truncated_rows_non_finite_values_and_empty_logs_are_errors() {
    let (_tmp, _, e) = spoiled(|t| t[..t.len() - 20].to_string());
    assert!(e.to_string().contains("expected 27 fields"), "{e}");
    let (_tmp, _, e) = spoiled(|t| set_field(t, 2, Column::X, "NaN"));
    assert!(
        e.to_string()
            .contains("line 3: x: `NaN` is not a finite number"),
        "{e}"
    );
    let (_tmp, _, e) = spoiled(|t| t.lines().next().unwrap_or("").to_string() + "\n");
    assert!(e.to_string().contains("no rows"), "{e}");
}

#[test]
fn garbled_metrics_or_timing_json_is_an_error_naming_it() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dirs = both_runs(tmp.path());
    for file in ["metrics.json", "timing.json"] {
        let path = dirs[1].join(file);
        let saved = fs::read(&path).ok();
        fs::write(&path, "{\"scenario\": ").expect("writing");
        let e = report(&dirs, &tmp.path().join("plots")).expect_err("garbled JSON");
        assert!(matches!(e, ReportError::Json { .. }), "{e:?}");
        assert!(
            e.to_string().starts_with(&path.display().to_string()),
            "{e}"
        );
        match saved {
            Some(bytes) => fs::write(&path, bytes).expect("restoring"),
            None => fs::remove_file(&path).expect("removing"),
        }
    }
}

#[test]
fn no_folders_is_an_error() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let e = report(&[], tmp.path()).expect_err("nothing to draw");
    assert!(matches!(e, ReportError::NoRuns));
}

#[test]
fn decimation_keeps_extremes_and_ends() {
    let n = 10_000;
    let t: Vec<f64> = (0..n).map(|k| k as f64 * 0.01).collect();
    let mut y: Vec<f64> = (0..n).map(|k| (k as f64 * 0.01).sin()).collect();
    y[4321] = 50.0; // a one-tick spike
    y[777] = -40.0;
    let d = decimate(&t, &y);
    assert!(d.len() <= 2 * TIME_BUCKETS + 2, "{} points", d.len());
    assert_eq!(d[0], (t[0], y[0]));
    assert_eq!(*d.last().expect("points"), (t[n - 1], y[n - 1]));
    assert!(d.contains(&(t[4321], 50.0)) && d.contains(&(t[777], -40.0)));
    assert!(d.windows(2).all(|w| w[0].0 < w[1].0), "time order");
    // Short series are kept whole.
    assert_eq!(decimate(&t[..100], &y[..100]).len(), 100);
}

/// A gain held at 100 up to a swap at tick 1403, then 103.6: the decimated line is flat up to
/// the bucket of the swap (it was one straight ramp from t = 0 to the swap).
#[test]
fn decimation_keeps_a_flat_stretch_flat() {
    let n: usize = 10_000;
    let swap = 1403;
    let t: Vec<f64> = (0..n).map(|k| k as f64 * 0.01).collect();
    let y: Vec<f64> = (0..n)
        .map(|k| if k < swap { 100.0 } else { 103.6 })
        .collect();
    let d = decimate(&t, &y);
    let bucket = n.div_ceil(TIME_BUCKETS);
    let before = t[swap - bucket];
    assert!(d.iter().filter(|p| p.0 < before).count() > 100, "{d:?}");
    for p in d.iter().filter(|p| p.0 < before) {
        assert_eq!(p.1, 100.0, "flat before the swap: {p:?}");
    }
    for p in d.iter().filter(|p| p.0 >= t[swap]) {
        assert_eq!(p.1, 103.6, "flat after it: {p:?}");
    }
    assert!(d.windows(2).all(|w| w[0].0 < w[1].0), "time order");
}

#[test]
fn tick_labels_are_short() {
    assert_eq!(tick_label(&0.1), "0.1");
    assert_eq!(tick_label(&(0.1 + 0.2)), "0.3");
    assert_eq!(tick_label(&-0.0), "0");
    assert_eq!(tick_label(&100.0), "100");
    assert_eq!(tick_label(&1e-5), "1.0e-5");
    assert_eq!(
        decades(3.0, 120.0, &[1.0, 2.0, 5.0]),
        [5.0, 10.0, 20.0, 50.0, 100.0]
    );
}

fn bench_row(name: &str, samples: u64, p50: f64) -> crate::offline::bench::BenchRow {
    crate::offline::bench::BenchRow {
        name: name.to_string(),
        latency: asv_run_folder::timing_json::LatencyStats {
            samples,
            p50,
            p90: p50 * 1.5,
            p99: p50 * 4.0,
            p999: p50 * 9.0,
            max: p50 * 30.0,
        },
        rate_per_s: None,
    }
}

#[test]
fn bench_plot_draws_the_rows_with_samples() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let report = crate::offline::bench::BenchReport {
        machine: "Test CPU @ 3.0 GHz, 8 cores, Linux 6.1 ".repeat(5),
        policy: "SCHED_OTHER".into(),
        period_us: 10_000.0,
        rows: vec![
            bench_row(
                "iceoryx2 ping-pong, blocking, every 10000 µs: RTT",
                1000,
                12.5,
            ),
            bench_row("cyclictest wake-up lateness", 0, 0.0),
            bench_row("asv tick loop: state → command", 500, 3.2),
        ],
        ratios: Vec::new(),
        notes: Vec::new(),
        controllers: Vec::new(),
        host: Default::default(),
    };
    let out = tmp.path().join("plots");
    let files = bench_plot(&report, &out).expect("bench_plot");
    assert_eq!(files, [out.join("bench.svg"), out.join("bench.png")]);
    assert!(files.iter().all(|f| f.is_file()));
    let texts = svg_texts(&files[0]);
    for t in [
        "iceoryx2 ping-pong, blocking, every 10000 µs: RTT",
        "asv tick loop: state → command",
        "p50",
        "p99.9",
        "max",
    ] {
        assert!(
            texts.iter().any(|x| x == t),
            "bench.svg lacks `{t}`: {texts:?}"
        );
    }
    assert!(
        !texts.iter().any(|x| x.contains("cyclictest")),
        "a row without samples is drawn"
    );
    let title = texts
        .iter()
        .find(|t| t.starts_with("asv bench — Test CPU"))
        .expect("title");
    assert!(
        title.ends_with('…') && title.chars().count() < 120,
        "{title}"
    );
    let (size, colours) = png_colours(&files[1]);
    assert_eq!(size, bench_size(2));
    for c in &PALETTE[..5] {
        assert!(
            colours.contains(&[c.0, c.1, c.2]),
            "a percentile is missing"
        );
    }
}

/// Writes `timing.csv` into `dir` for ticks `0..n` of a realtime run: every 50th tick a
/// deadline miss, every 70th skipped, the rest applied.
fn write_timing_csv(dir: &Path, n: u64) {
    use asv_run_folder::record::{TickTiming, TimingWriter, Verdict};
    let mut w = TimingWriter::new(Vec::new()).expect("a Vec accepts");
    for k in 0..n {
        let verdict = match k {
            k if k % 50 == 49 => Verdict::DeadlineMiss,
            k if k % 70 == 69 => Verdict::Skipped,
            _ => Verdict::Applied,
        };
        let applied = verdict == Verdict::Applied;
        w.row(&TickTiming {
            tick: k,
            wake_lateness_ns: Some(1_000 + 37 * k),
            state_to_controller_ns: applied.then_some(5_000),
            compute_ns: applied.then_some(2_000),
            command_to_plant_ns: applied.then_some(4_000 + k),
            state_to_cmd_ns: applied.then_some(11_000 + k),
            verdict,
            epoch: 1,
        })
        .expect("a Vec accepts");
    }
    fs::write(dir.join("timing.csv"), w.finish().expect("flushes")).expect("writing timing.csv");
}

/// Both runs, the first with `timing.json` and 500 rows of `timing.csv`.
fn timed_runs() -> (tempfile::TempDir, Vec<PathBuf>) {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dirs = both_runs(tmp.path());
    write_json(
        &dirs[0].join("timing.json"),
        &timing(stats(3.5), stats(11.0)),
    )
    .expect("writing timing.json");
    write_timing_csv(&dirs[0], 500);
    (tmp, dirs)
}

#[test]
fn timing_csv_adds_the_timing_figure_with_the_deadline_and_the_failsafes() {
    let (tmp, dirs) = timed_runs();
    let out = tmp.path().join("plots");
    let files = report(&dirs, &out).expect("report");
    let mut want = expected_files(&out, true);
    want.extend(["timing.svg", "timing.png"].map(|f| out.join(f)));
    assert_eq!(files, want);
    let texts = svg_texts(&out.join("timing.svg"));
    for t in [
        "pid / circular",
        "command deadline (realtime)",
        "deadline miss / rejected command",
        "skipped tick",
        "Wake-up lateness per tick (after t₀ + k·T)",
        "Loop latency per tick (state_k → cmd_k)",
        "t [s]",
        // The deadline (8000 µs) sets the top of the log axis.
        "5000",
    ] {
        assert!(texts.iter().any(|x| x == t), "timing.svg lacks `{t}`");
    }
    // Only the run with timing.csv is in its legend.
    assert!(!texts.iter().any(|x| x == "fuzzy-pid / circular"));
    let (size, colours) = png_colours(&out.join("timing.png"));
    assert_eq!(size, size_of("timing"));
    assert!(
        colours.contains(&[200, 0, 0]),
        "no deadline line or miss marks"
    );
    assert!(colours.contains(&[PALETTE[0].0, PALETTE[0].1, PALETTE[0].2]));
}

#[test]
fn the_latency_figure_has_the_deadline_and_every_ticks_histogram() {
    let (tmp, dirs) = timed_runs();
    let out = tmp.path().join("plots");
    report(&dirs, &out).expect("report");
    let texts = svg_texts(&out.join("latency.svg"));
    for t in [
        "command deadline 8000 µs",
        "state_k → cmd_k, every tick",
        "ticks per bin (log scale)",
        "deadline",
    ] {
        assert!(
            texts.iter().any(|x| x == t),
            "latency.svg lacks `{t}`: {texts:?}"
        );
    }
    // 500 rows, every 50th a miss and every 70th skipped: the bins hold the applied ones,
    // 11.000 to 11.499 µs (two bins of a tenth of a decade: 10^1.0..10^1.1).
    let series = super::ticks::read_ticks(&dirs[0].join("timing.csv"), 500)
        .expect("reads")
        .expect("exists");
    let applied = (0..500u64).filter(|k| k % 50 != 49 && k % 70 != 69).count() as u64;
    assert_eq!(series.hist.iter().sum::<u64>(), applied);
    let bin = super::ticks::hist_bin(11.2);
    assert_eq!(series.hist[bin], applied, "all in one bin");
    assert!(super::ticks::hist_edge(bin) <= 11.0 && 11.499 < super::ticks::hist_edge(bin + 1));
}

/// A run of `s` with a swap at tick 100 and another instance of the same law at 300, its
/// `run.json` saying the second was a restart when `restart` (else no `run.json`), and the
/// scenario kept beside it.
fn write_run_with_events(root: &Path, s: &Scenario, run_json: bool) -> PathBuf {
    use asv_run_folder::run_json::{timeline, RunInfo, Stamp};
    let dir = root.join("events");
    fs::create_dir_all(&dir).expect("creating the run folder");
    let swaps = vec![
        crate::sim::ScheduledSwap {
            tick: 100,
            kind: ControllerKind::FuzzyPid,
        },
        crate::sim::ScheduledSwap {
            tick: 300,
            kind: ControllerKind::FuzzyPid,
        },
    ];
    let records = simulate(
        s,
        &SimOptions {
            controller: ControllerKind::Pid,
            swaps,
        },
    );
    write_log_file(&dir, &records).expect("writing log.csv");
    let m = metrics::compute(&s.name, &records, s.dt).expect("the run has ticks");
    write_json(&dir.join("metrics.json"), &m).expect("writing metrics.json");
    fs::write(dir.join("scenario.toml"), s.text()).expect("the scenario copy");
    if run_json {
        let mut acc = metrics::Accumulator::new(s.dt, s.ticks());
        records.iter().for_each(|r| acc.push(r));
        let swap = SwapRecord {
            tick: 100,
            from: "pid#1".into(),
            to: "fuzzy-pid#2".into(),
            largest_change_before: 0.0,
            command_jump: 0.0,
        };
        let restart = RestartRecord {
            tick: 299,
            process: "controller".into(),
            reason: "killed by signal 9".into(),
        };
        let info = RunInfo {
            controller_timeline: timeline(acc.stretches(), Some((&[swap], &[restart], &[]))),
            ..crate::describe::run_info("simulate", Stamp::now(), &dir)
        };
        write_json(&dir.join("run.json"), &info).expect("writing run.json");
    }
    dir
}

#[test]
fn time_plots_mark_swaps_and_restarts_and_the_commands_their_limits() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let s = scenario();
    let dir = write_run_with_events(tmp.path(), &s, true);
    let out = tmp.path().join("plots");
    report(std::slice::from_ref(&dir), &out).expect("report");
    for fig in ["pose", "errors", "commands", "gains"] {
        let texts = svg_texts(&out.join(format!("{fig}.svg")));
        let panels = if fig == "gains" { 9 } else { 3 };
        let count = |t: &str| texts.iter().filter(|x| *x == t).count();
        assert_eq!(
            count("→ fuzzy-pid#2"),
            panels,
            "{fig}: the swap on every panel"
        );
        assert_eq!(count("restart → fuzzy-pid#3"), panels, "{fig}: the restart");
    }
    let texts = svg_texts(&out.join("commands.svg"));
    // τ_x saturates at the start: its limits are drawn; the other two stay far below theirs
    // in 5 s, which their captions say instead of squashing the commands.
    for t in [
        "τ_max 20 N",
        "−τ_max 20 N",
        "Sway force τ_y (τ_max 20 N, off scale)",
        "Yaw moment τ_ψ (τ_max 5 N·m, off scale)",
    ] {
        assert_eq!(
            texts.iter().filter(|x| *x == t).count(),
            1,
            "`{t}`: {texts:?}"
        );
    }
    // Without run.json the log alone tells a new epoch of the same law: a restart too.
    fs::remove_file(dir.join("run.json")).expect("removing run.json");
    fs::remove_file(dir.join("scenario.toml")).expect("removing the scenario");
    report(std::slice::from_ref(&dir), &out).expect("report");
    let texts = svg_texts(&out.join("pose.svg"));
    assert!(texts.iter().any(|t| t == "restart → fuzzy-pid#3"));
    let texts = svg_texts(&out.join("commands.svg"));
    assert!(
        !texts.iter().any(|t| t.contains("τ_max")),
        "no scenario, no limits"
    );
}

#[test]
fn legends_carry_the_rmse_and_heading_can_be_in_degrees() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let s = scenario();
    let dir = write_run(tmp.path(), &s, ControllerKind::Pid);
    let m: asv_run_folder::metrics_json::Metrics =
        serde_json::from_str(&fs::read_to_string(dir.join("metrics.json")).expect("metrics"))
            .expect("metrics.json");
    let out = tmp.path().join("plots");
    let opts = ReportOptions {
        degrees: true,
        size: Some((640, 480)),
    };
    report_with(std::slice::from_ref(&dir), &out, &opts).expect("report");
    let errors = svg_texts(&out.join("errors.svg"));
    let want = format!(
        "pid / circular — RMSE x {:.3} m, y {:.3} m, ψ {:.3} deg",
        m.x.rmse,
        m.y.rmse,
        m.psi.rmse.to_degrees()
    );
    assert!(errors.contains(&want), "no `{want}` in {errors:?}");
    assert!(errors.iter().any(|t| t == "e_ψ [deg]"));
    let path = svg_texts(&out.join("path.svg"));
    let want = format!("pid / circular — RMSE {:.3} m", m.position.rmse);
    assert!(path.contains(&want), "no `{want}` in {path:?}");
    let pose = svg_texts(&out.join("pose.svg"));
    assert!(pose.iter().any(|t| t == "ψ [deg]"));
    // Every figure at the size asked for.
    for fig in FIGURES {
        let (size, _) = png_colours(&out.join(format!("{fig}.png")));
        assert_eq!(size, (640, 480), "{fig}");
    }
    // The path's start and end each carry a heading glyph, and the end a square.
    let text = fs::read_to_string(out.join("path.svg")).expect("path.svg");
    assert!(text.matches("<polygon").count() >= 2, "heading glyphs");
    // Radians by default.
    report(std::slice::from_ref(&dir), &out).expect("report");
    assert!(svg_texts(&out.join("pose.svg"))
        .iter()
        .any(|t| t == "ψ [rad]"));
}

#[test]
fn a_malformed_timing_csv_is_an_error_naming_its_line() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let s = scenario();
    let dir = write_run(tmp.path(), &s, ControllerKind::Pid);
    write_timing_csv(&dir, 10);
    let path = dir.join("timing.csv");
    let text = fs::read_to_string(&path).expect("reading timing.csv");
    fs::write(&path, text.replacen(",applied,", ",late,", 2)).expect("writing");
    let e = report(std::slice::from_ref(&dir), &tmp.path().join("plots"))
        .expect_err("a spoiled timing.csv must be refused");
    assert!(e.is_bad_input(), "{e}");
    assert_eq!(
        e.to_string(),
        format!(
            "{}: line 2: verdict: `late` is not a verdict; expected one of `applied`, \
             `deadline-miss`, `rejected`, `skipped`",
            path.display()
        )
    );
}

/// The number of points of every `<polyline>` (a line) in the SVG whose stroke is `colour`.
fn svg_polylines(path: &Path, colour: RGBColor) -> Vec<usize> {
    let text = fs::read_to_string(path).expect("reading the SVG");
    let doc = roxmltree::Document::parse(&text).expect("an SVG is XML");
    let hex = format!("#{:02X}{:02X}{:02X}", colour.0, colour.1, colour.2);
    doc.descendants()
        .filter(|n| n.tag_name().name() == "polyline")
        .filter(|n| {
            n.attribute("stroke")
                .is_some_and(|s| s.eq_ignore_ascii_case(&hex))
        })
        .map(|n| {
            n.attribute("points")
                .unwrap_or_default()
                .split_whitespace()
                .count()
        })
        .collect()
}

#[test]
fn the_timing_figure_is_against_time_and_marks_swaps_and_restarts() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = write_run_with_events(tmp.path(), &scenario(), true);
    write_timing_csv(&dir, 500);
    let out = tmp.path().join("plots");
    report(std::slice::from_ref(&dir), &out).expect("report");
    let texts = svg_texts(&out.join("timing.svg"));
    let count = |t: &str| texts.iter().filter(|x| *x == t).count();
    // As on every other time panel: the swap and the restart on both panels.
    assert_eq!(count("→ fuzzy-pid#2"), 2, "the swap: {texts:?}");
    assert_eq!(count("restart → fuzzy-pid#3"), 2, "the restart: {texts:?}");
    // Against t = k·dt: 500 ticks of 0.01 s end at 5 s, not at tick 500.
    assert_eq!((count("t [s]"), count("tick")), (1, 0), "{texts:?}");
    assert_eq!(count("400"), 0, "a tick label: {texts:?}");
}

#[test]
fn the_timing_figure_of_a_long_run_is_a_band_under_a_line_of_a_few_hundred_points() {
    let (tmp, dirs) = timed_runs();
    write_timing_csv(&dirs[0], 10_000);
    let out = tmp.path().join("plots");
    report(&dirs[..1], &out).expect("report");
    let svg = out.join("timing.svg");
    // The legend's swatch is a line of two points.
    let lines: Vec<usize> = svg_polylines(&svg, PALETTE[0])
        .into_iter()
        .filter(|n| *n > 2)
        .collect();
    // One line per panel, of at most 300 buckets' maxima: 10,000 ticks read into 1250
    // buckets drew 2500 points, a zigzag that filled the panel.
    assert_eq!(lines.len(), 2, "{lines:?}");
    assert!(lines.iter().all(|n| (100..=300).contains(n)), "{lines:?}");
    let text = fs::read_to_string(&svg).expect("reading the SVG");
    assert!(
        text.contains("<polygon") && text.contains("fill=\"#1F77B4\""),
        "no band from the minima to the maxima"
    );
}

/// A study row of path `circle`, case `calm`.
fn study_row(controller: &str, seed: u64, rmse: [f64; 3]) -> crate::offline::study::StudyRow {
    crate::offline::study::StudyRow {
        label: "circle".into(),
        scenario: "circular".into(),
        controller: controller.into(),
        case: "calm".into(),
        seed: Some(seed),
        rmse,
        iae: rmse,
        position_rmse: rmse[0],
    }
}

/// The study figure of path `circle`, case `calm`, four seeds: x RMSE 0.0023..0.0025 (its
/// labels repeated at four decimals), y RMSE 0.0002..0.0012 (mixed 2.0e-4 with 0.001).
fn study_texts() -> Vec<String> {
    use crate::offline::study::summarize;
    let rows: Vec<_> = (0..4u64)
        .flat_map(|s| {
            let e = s as f64 * 1e-5;
            [
                study_row("pid", s, [0.0023 + e, 0.0002 + e, 0.5 + e]),
                study_row("fuzzy-pid", s, [0.0024 + 2.0 * e, 0.0012 - e, 0.4]),
            ]
        })
        .collect();
    let tmp = tempfile::tempdir().expect("temp dir");
    study_plot(&rows, &summarize(&rows), tmp.path()).expect("study_plot");
    svg_texts(&tmp.path().join("study.svg"))
}

#[test]
fn the_study_figure_draws_the_paired_differences() {
    let texts = study_texts();
    for axis in ["x RMSE [m]", "y RMSE [m]", "ψ RMSE [rad]"] {
        let caption = format!("circle: {axis}, Fuzzy-PID − PID");
        assert!(texts.contains(&caption), "no `{caption}`: {texts:?}");
    }
    assert!(texts.iter().any(|t| t == "Δ x RMSE [m]"), "{texts:?}");
}

#[test]
fn the_study_figures_axes_are_labelled_distinctly_in_one_format_each() {
    let texts = study_texts();
    // Each axis' labels are a run of numbers between texts that are not.
    let mut axes: Vec<Vec<&str>> = vec![Vec::new()];
    for t in texts.iter().filter(|t| !t.is_empty()) {
        match t.parse::<f64>() {
            Ok(_) => axes.last_mut().expect("one").push(t),
            Err(_) if axes.last().is_some_and(|a| !a.is_empty()) => axes.push(Vec::new()),
            Err(_) => {}
        }
    }
    // (scientific, decimals)
    let form = |t: &str| match t.split_once('e') {
        Some((m, _)) => (true, m.split_once('.').map_or(0, |(_, d)| d.len())),
        None => (false, t.split_once('.').map_or(0, |(_, d)| d.len())),
    };
    let axes: Vec<Vec<&str>> = axes.into_iter().filter(|a| !a.is_empty()).collect();
    assert!(axes.len() >= 3, "the value axes: {texts:?}");
    for labels in &axes {
        let distinct: HashSet<&&str> = labels.iter().collect();
        assert_eq!(distinct.len(), labels.len(), "repeated: {labels:?}");
        let forms: HashSet<_> = labels
            .iter()
            .filter(|t| **t != "0")
            .map(|t| form(t))
            .collect();
        assert!(forms.len() <= 1, "mixed formats: {labels:?}");
    }
}

#[test]
fn axis_labels_take_their_precision_from_the_span() {
    let labels = |lo: f64, hi: f64| {
        let f = AxisLabels::new(lo..hi, 10);
        plotters::coord::types::RangedCoordf64::from(lo..hi)
            .key_points(10)
            .iter()
            .map(|v| f.label(v))
            .collect::<Vec<_>>()
    };
    assert_eq!(
        labels(0.00229, 0.00251)[..3],
        ["0.00230", "0.00235", "0.00240"]
    );
    assert_eq!(labels(0.0, 1.0)[..3], ["0", "0.2", "0.4"]);
    assert_eq!(labels(0.0, 0.0005)[..3], ["0", "1e-4", "2e-4"]);
    assert_eq!(labels(-10.0, 10.0)[..2], ["-10", "-5"]);
}
