//! `run.mcap` read back with the MCAP library and with Foxglove's Python reader: one message
//! per channel per tick, each equal to the log's row to the bit, log times of the run's date
//! (`started_utc` plus `t_k`), the reference path drawn at tick 0 and a growing track,
//! zstd chunks, Foxglove's schemas for the 3-D panel; `asv export` of the folder gives the
//! same bytes as `--mcap` did.

mod support;

use std::collections::BTreeMap;
use std::fs;
use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::Output;

use asv_run_folder::record::mcap_log::track_every;
use asv_run_folder::run_json::{RunInfo, Stamp};
use asv_testkit::python;
use serde_json::Value;
use support::{read_log, repo};

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn asv(args: &[&str]) -> Output {
    support::asv_command()
        .args(args)
        .current_dir(repo())
        .stdin(std::process::Stdio::null())
        .output()
        .expect("asv starts")
}

fn utf8(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// Every message of the file, by topic: (log time, JSON).
fn read_mcap(path: &Path) -> BTreeMap<String, Vec<(u64, Value)>> {
    let bytes = fs::read(path).expect("run.mcap");
    let mut by_topic: BTreeMap<String, Vec<(u64, Value)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.expect("a message");
        assert_eq!(m.channel.message_encoding, "json");
        let schema = m
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        assert_eq!(schema.encoding, "jsonschema");
        serde_json::from_slice::<Value>(&schema.data).expect("the schema is JSON");
        assert_eq!(m.log_time, m.publish_time);
        let v: Value = serde_json::from_slice(&m.data).expect("a JSON message");
        by_topic
            .entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, v));
    }
    let summary = mcap::Summary::read(&bytes)
        .expect("a summary")
        .expect("with a summary");
    let schemas: Vec<&str> = summary.schemas.values().map(|s| s.name.as_str()).collect();
    for name in [
        "asv.State",
        "foxglove.PoseInFrame",
        "foxglove.SceneUpdate",
        "foxglove.FrameTransform",
    ] {
        assert!(schemas.contains(&name), "{schemas:?}");
    }
    by_topic
}

fn f(v: &Value) -> f64 {
    v.as_f64().expect("a number")
}

/// Tick 0's UTC in ns: the folder's `started_utc`.
fn start_ns(dir: &Path) -> u64 {
    let info = RunInfo::read(dir).expect("run.json");
    Stamp::parse_rfc3339(&info.started_utc)
        .expect("an RFC 3339 stamp")
        .unix_ns()
}

/// The file read by Foxglove's own Python reader (`tests/scripts/read_mcap.py`): every chunk
/// zstd, and the same messages as the Rust reader found.
fn assert_python_reads(path: &Path, m: &BTreeMap<String, Vec<(u64, Value)>>) {
    let o = std::process::Command::new(python::python())
        .arg(repo().join("tests/scripts/read_mcap.py"))
        .arg(path)
        .output()
        .expect("python starts");
    assert!(o.status.success(), "{}", stderr(&o));
    let read: Value = serde_json::from_slice(&o.stdout).expect("the reader's JSON");
    let chunks = read["chunks"].as_array().expect("chunks");
    assert!(!chunks.is_empty());
    assert!(chunks.iter().all(|c| c == "zstd"), "{chunks:?}");
    for (topic, messages) in m {
        assert_eq!(read["counts"][topic], messages.len(), "{topic}");
        assert_eq!(read["first"][topic], messages[0].0, "{topic}");
    }
}

/// The file says what the log says, tick by tick.
fn assert_matches_log(dir: &Path, with_timing: bool) {
    let log = read_log(&dir.join("log.csv"));
    let m = read_mcap(&dir.join("run.mcap"));
    assert_python_reads(&dir.join("run.mcap"), &m);
    let start = start_ns(dir);
    let n = log.rows.len();
    let count = |topic: &str| m.get(topic).map_or(0, Vec::len);
    for topic in [
        "/asv/state",
        "/asv/reference",
        "/asv/command",
        "/asv/pose",
        "/asv/reference_pose",
    ] {
        assert_eq!(count(topic), n, "{topic}");
    }
    let timed = if with_timing { n } else { 0 };
    assert_eq!(
        (count("/asv/applied"), count("/asv/timing")),
        (timed, timed)
    );
    assert_eq!((count("/asv/scene"), count("/tf")), (1, 1));
    for (k, row) in log.rows.iter().enumerate() {
        let ns = start + (row.get("t") * 1e9).round() as u64;
        let (t, state) = &m["/asv/state"][k];
        assert_eq!(*t, ns, "tick {k}: the run's date plus the tick clock");
        assert_eq!(state["tick"], k as u64);
        assert_eq!(f(&state["t"]).to_bits(), row.get("t").to_bits());
        for c in ["x", "y", "psi", "u", "v", "r"] {
            assert_eq!(f(&state[c]).to_bits(), row.get(c).to_bits(), "tick {k} {c}");
        }
        let (_, reference) = &m["/asv/reference"][k];
        for c in ["x_ref", "y_ref", "psi_ref", "e_x", "e_y", "e_psi"] {
            assert_eq!(
                f(&reference[c]).to_bits(),
                row.get(c).to_bits(),
                "tick {k} {c}"
            );
        }
        let (_, command) = &m["/asv/command"][k];
        for c in ["tau_x", "tau_y", "tau_psi", "kp_x", "ki_y", "kd_psi"] {
            assert_eq!(
                f(&command[c]).to_bits(),
                row.get(c).to_bits(),
                "tick {k} {c}"
            );
        }
        assert_eq!(command["controller"], row.controller.as_str());
        let (_, pose) = &m["/asv/pose"][k];
        assert_eq!(pose["frame_id"], "ned");
        let sec = pose["timestamp"]["sec"].as_u64().expect("sec");
        let nsec = pose["timestamp"]["nsec"].as_u64().expect("nsec");
        assert_eq!(sec * 1_000_000_000 + nsec, ns, "tick {k}: the pose's stamp");
        let p = &pose["pose"];
        assert_eq!(f(&p["position"]["x"]).to_bits(), row.get("x").to_bits());
        assert_eq!(f(&p["position"]["y"]).to_bits(), row.get("y").to_bits());
        let half = row.get("psi") / 2.0;
        assert_eq!(f(&p["orientation"]["z"]).to_bits(), half.sin().to_bits());
        assert_eq!(f(&p["orientation"]["w"]).to_bits(), half.cos().to_bits());
    }
    if with_timing {
        let timing = fs::read_to_string(dir.join("timing.csv")).expect("timing.csv");
        let header: Vec<&str> = timing
            .lines()
            .next()
            .expect("a header")
            .split(',')
            .collect();
        for (line, (_, t)) in timing.lines().skip(1).zip(&m["/asv/timing"]) {
            for (name, field) in header.iter().zip(line.split(',')) {
                if name.ends_with("_ns") {
                    let want = field
                        .parse::<u64>()
                        .ok()
                        .map(Value::from)
                        .unwrap_or(Value::Null);
                    assert_eq!(t[*name], want, "{name}");
                }
            }
        }
        for (line, (_, a)) in timing.lines().skip(1).zip(&m["/asv/applied"]) {
            let verdict = header
                .iter()
                .position(|h| *h == "verdict")
                .expect("a verdict column");
            assert_eq!(
                a["verdict"],
                line.split(',').nth(verdict).expect("a verdict")
            );
        }
    }
    assert_scene(&m, &log, start);
    // `world` is z-up: north and east swap and down flips.
    let (t, tf) = &m["/tf"][0];
    assert_eq!(
        (*t, &tf["parent_frame_id"], &tf["child_frame_id"]),
        (start, &Value::from("world"), &Value::from("ned"))
    );
}

fn points(scene: &Value) -> &Vec<Value> {
    scene["entities"][0]["lines"][0]["points"]
        .as_array()
        .expect("points")
}

/// The 3-D panel: the whole reference path at tick 0 (one point per tick of a short run),
/// and the track republished every `track_every` ticks and at the end, growing to the last
/// row.
fn assert_scene(m: &BTreeMap<String, Vec<(u64, Value)>>, log: &asv_testkit::log::Log, start: u64) {
    let n = log.rows.len();
    let (t, scene) = &m["/asv/scene"][0];
    assert_eq!(*t, start, "the reference path is there from tick 0");
    assert_eq!(scene["entities"][0]["id"], "reference");
    let path = points(scene);
    assert_eq!(path.len(), n);
    assert_eq!(
        f(&path[n - 1]["x"]).to_bits(),
        log.rows[n - 1].get("x_ref").to_bits()
    );
    let tracks = &m["/asv/track"];
    let every = track_every(n as u64) as usize;
    assert_eq!(
        tracks.len(),
        n.div_ceil(every) + usize::from(!(n - 1).is_multiple_of(every))
    );
    for (i, (_, track)) in tracks.iter().enumerate() {
        let k = (i * every).min(n - 1);
        let p = points(track);
        assert_eq!(track["entities"][0]["id"], "track");
        assert_eq!(p.len(), k + 1, "update {i}");
        assert_eq!(
            f(&p[k]["y"]).to_bits(),
            log.rows[k].get("y").to_bits(),
            "update {i}"
        );
    }
}

#[test]
fn a_simulated_run_opens_as_mcap_with_every_tick() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = support::record_in(
        tmp.path(),
        "simulate config/circular.toml --duration 10 --swap-at 4=fuzzy-pid --mcap",
    );
    assert_matches_log(&out, false);
    assert_eq!(
        fs::metadata(out.join("run.mcap"))
            .expect("run.mcap")
            .permissions()
            .mode()
            & 0o777,
        0o600
    );
}

/// `asv export` dates the file from `run.json`'s `started_utc`; a folder without `run.json`
/// says nothing of when it ran and starts at 0; a stamp not of the writer's form is refused.
#[test]
fn export_dates_the_file_from_run_json_or_from_0_without_one() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = support::record_in(tmp.path(), "simulate config/circular.toml --duration 1");
    let first_state = |file: &Path| read_mcap(file)["/asv/state"][0].0;
    let dated = tmp.path().join("dated.mcap");
    let o = asv(&["export", utf8(&out), "--mcap", "--out", utf8(&dated)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(first_state(&dated), start_ns(&out));
    let info = fs::read_to_string(out.join("run.json")).expect("run.json");
    let stamp = RunInfo::read(&out).expect("run.json").started_utc;
    fs::write(out.join("run.json"), info.replace(&stamp, "yesterday")).expect("spoiling");
    let o = asv(&[
        "export",
        utf8(&out),
        "--mcap",
        "--out",
        utf8(&tmp.path().join("x.mcap")),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("started_utc `yesterday`"),
        "{}",
        stderr(&o)
    );
    fs::remove_file(out.join("run.json")).expect("removing run.json");
    let undated = tmp.path().join("undated.mcap");
    let o = asv(&["export", utf8(&out), "--mcap", "--out", utf8(&undated)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(first_state(&undated), 0);
}

#[test]
fn a_multiprocess_run_carries_its_timing_and_export_gives_the_same_bytes() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = support::record_in(
        tmp.path(),
        "run config/circular.toml --lockstep --duration 10 --swap-at 4=fuzzy-pid --mcap",
    );
    assert_matches_log(&out, true);
    let again = tmp.path().join("again.mcap");
    let o = asv(&["export", utf8(&out), "--mcap", "--out", utf8(&again)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        fs::read(&again).expect("export"),
        fs::read(out.join("run.mcap")).expect("run.mcap")
    );
    // The folder's own file exists: replaced only with --force.
    let o = asv(&["export", utf8(&out), "--mcap"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("exists (pass --force to replace it)"),
        "{}",
        stderr(&o)
    );
    let o = asv(&["export", utf8(&out), "--mcap", "--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn exporting_a_broken_folder_is_refused_and_leaves_nothing() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("run");
    let o = asv(&[
        "simulate",
        "config/circular.toml",
        "--duration",
        "1",
        "-q",
        "--out",
        utf8(&out),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut text = fs::read_to_string(out.join("log.csv")).expect("log.csv");
    text = text.replacen("\n5,", "\n5x,", 1);
    fs::write(out.join("log.csv"), text).expect("breaking the log");
    let o = asv(&["export", utf8(&out), "--mcap"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("log.csv: line 7"), "{}", stderr(&o));
    let left: Vec<_> = fs::read_dir(&out)
        .expect("listing")
        .map(|e| e.expect("entry").file_name())
        .collect();
    assert!(
        !left.iter().any(|n| n.to_string_lossy().contains("mcap")),
        "{left:?}"
    );
    let o = asv(&["export", utf8(&tmp.path().join("missing")), "--mcap"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}
