//! `run.mcap` read back with the MCAP library: what Foxglove needs to play a run well.

use std::collections::BTreeMap;
use std::io::Cursor;

use asv_controller::ControllerKind;
use serde_json::Value;

use super::*;
use crate::record::ControllerLabel;

/// 2026-12-14T16:05:03Z.
const START: u64 = 1_797_264_303_000_000_000;
const DT: f64 = 0.01;

fn row(k: u64) -> TickRecord {
    let t = k as f64 * DT;
    let eta_ref = [10.0 * t.cos(), 10.0 * t.sin(), t];
    let eta = [eta_ref[0] + 0.5, eta_ref[1], t];
    TickRecord::new(
        k,
        t,
        eta,
        [1.0, 0.0, 0.1],
        eta_ref,
        [0.0; 3],
        [1.0; 9],
        ControllerLabel::builtin(ControllerKind::Pid, 1),
    )
}

/// The bytes of `run.mcap` for `ticks` rows of [`row`], starting at `start`.
fn file(ticks: u64, start: u64) -> Vec<u8> {
    let mut path = McapOptions::reference_points();
    for k in 0..ticks {
        let r = row(k);
        path.push(k, [r.eta_ref[0], r.eta_ref[1]]);
    }
    let options = McapOptions {
        start_utc_ns: start,
        planned: ticks,
        reference_path: path,
    };
    let mut log = McapLog::new(Cursor::new(Vec::new()), &options).expect("a new file");
    for k in 0..ticks {
        log.push(&row(k)).expect("a row");
    }
    log.finish().expect("finished").into_inner()
}

/// Every message by topic: (log time, JSON).
fn messages(bytes: &[u8]) -> BTreeMap<String, Vec<(u64, Value)>> {
    let mut by_topic: BTreeMap<String, Vec<(u64, Value)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(bytes).expect("an MCAP file") {
        let m = m.expect("a message");
        let v = serde_json::from_slice(&m.data).expect("JSON");
        by_topic
            .entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, v));
    }
    by_topic
}

fn summary(bytes: &[u8]) -> mcap::Summary {
    mcap::Summary::read(bytes)
        .expect("a summary")
        .expect("with a summary")
}

/// Foxglove shows log times as dates: they are tick 0's UTC plus `t_k`, while the messages
/// keep the tick clock; the same input gives the same bytes.
#[test]
fn log_times_are_the_start_utc_plus_the_tick_time() {
    let bytes = file(5, START);
    let m = messages(&bytes);
    for (k, (ns, state)) in m["/asv/state"].iter().enumerate() {
        let t_ns = (k as f64 * DT * 1e9).round() as u64;
        assert_eq!(*ns, START + t_ns, "tick {k}");
        assert_eq!(
            (state["tick"].as_u64(), state["t"].as_f64()),
            (Some(k as u64), Some(k as f64 * DT))
        );
    }
    let (ns, pose) = &m["/asv/pose"][3];
    let stamp = pose["timestamp"]["sec"].as_u64().expect("sec") * 1_000_000_000
        + pose["timestamp"]["nsec"].as_u64().expect("nsec");
    assert_eq!(stamp, *ns, "the pose's own stamp is its log time");
    assert_eq!(m["/tf"][0].0, START);
    assert_eq!(file(5, START), bytes);
    assert_ne!(file(5, START + 1), bytes);
}

fn line_points(scene: &Value) -> Vec<(f64, f64)> {
    scene["entities"][0]["lines"][0]["points"]
        .as_array()
        .expect("points")
        .iter()
        .map(|p| (p["x"].as_f64().expect("x"), p["y"].as_f64().expect("y")))
        .collect()
}

/// The 3-D panel has the whole reference path from tick 0, and a track that grows as the run
/// plays, at a bounded rate and with bounded points.
#[test]
fn the_reference_is_drawn_at_tick_0_and_the_track_grows() {
    let ticks = 1000;
    let m = messages(&file(ticks, START));
    let scenes = &m["/asv/scene"];
    assert_eq!(scenes.len(), 1);
    let (ns, scene) = &scenes[0];
    assert_eq!(*ns, START);
    assert_eq!(scene["entities"][0]["id"], "reference");
    let path = line_points(scene);
    assert_eq!(path.len(), ticks as usize);
    let last = row(ticks - 1).eta_ref;
    assert_eq!(path[path.len() - 1], (last[0], last[1]));
    let tracks = &m["/asv/track"];
    let every = track_every(ticks);
    assert_eq!(
        tracks.len() as u64,
        ticks.div_ceil(every) + 1,
        "and at the end"
    );
    let mut before = 0;
    for (i, (ns, track)) in tracks.iter().enumerate() {
        assert_eq!(track["entities"][0]["id"], "track");
        let points = line_points(track);
        assert!(points.len() > before && points.len() <= MAX_TRACK_POINTS + 1);
        before = points.len();
        let k = (i as u64 * every).min(ticks - 1);
        assert_eq!(
            *ns,
            START + (k as f64 * DT * 1e9).round() as u64,
            "update {i}"
        );
        let eta = row(k).eta;
        assert_eq!(points[points.len() - 1], (eta[0], eta[1]), "update {i}");
    }
}

/// Chunks are zstd: the file is a fraction of its JSON, and the readers all take zstd.
#[test]
fn chunks_are_zstd_compressed() {
    let bytes = file(2000, START);
    let summary = summary(&bytes);
    assert!(!summary.chunk_indexes.is_empty());
    for c in &summary.chunk_indexes {
        assert_eq!(c.compression, "zstd");
        assert!(c.compressed_size * 3 < c.uncompressed_size, "{c:?}");
    }
}

/// The fields of each message Foxglove publishes (foxglove-sdk `schemas/proto/foxglove/`),
/// as paths through `properties` (and `items` for arrays).
const FIELDS: [(&str, &[&str]); 3] = [
    (
        "foxglove.PoseInFrame",
        &[
            "timestamp.sec",
            "timestamp.nsec",
            "frame_id",
            "pose.position.x",
            "pose.orientation.w",
        ],
    ),
    (
        "foxglove.FrameTransform",
        &[
            "timestamp.sec",
            "timestamp.nsec",
            "parent_frame_id",
            "child_frame_id",
            "translation.z",
            "rotation.w",
        ],
    ),
    (
        "foxglove.SceneUpdate",
        &[
            "deletions.timestamp.nsec",
            "deletions.type",
            "deletions.id",
            "entities.timestamp.sec",
            "entities.frame_id",
            "entities.id",
            "entities.lifetime.nsec",
            "entities.frame_locked",
            "entities.metadata.key",
            "entities.metadata.value",
            "entities.arrows.pose.position.x",
            "entities.arrows.shaft_length",
            "entities.arrows.shaft_diameter",
            "entities.arrows.head_length",
            "entities.arrows.head_diameter",
            "entities.arrows.color.a",
            "entities.cubes.pose.orientation.w",
            "entities.cubes.size.z",
            "entities.cubes.color.r",
            "entities.spheres.pose.position.y",
            "entities.spheres.size.x",
            "entities.spheres.color.g",
            "entities.cylinders.pose.position.z",
            "entities.cylinders.size.y",
            "entities.cylinders.bottom_scale",
            "entities.cylinders.top_scale",
            "entities.cylinders.color.b",
            "entities.lines.type",
            "entities.lines.pose.position.x",
            "entities.lines.thickness",
            "entities.lines.scale_invariant",
            "entities.lines.points.x",
            "entities.lines.color.a",
            "entities.lines.colors.r",
            "entities.lines.indices",
            "entities.triangles.pose.orientation.x",
            "entities.triangles.points.z",
            "entities.triangles.color.r",
            "entities.triangles.colors.g",
            "entities.triangles.indices",
            "entities.texts.pose.position.x",
            "entities.texts.billboard",
            "entities.texts.font_size",
            "entities.texts.scale_invariant",
            "entities.texts.color.a",
            "entities.texts.text",
            "entities.models.pose.position.x",
            "entities.models.scale.x",
            "entities.models.color.a",
            "entities.models.override_color",
            "entities.models.url",
            "entities.models.media_type",
            "entities.models.data",
        ],
    ),
];

/// Whether `schema` has the field at `path` (arrays are entered through `items`).
fn has(schema: &Value, path: &str) -> bool {
    let mut at = schema;
    for part in path.split('.') {
        if at["type"] == "array" {
            at = &at["items"];
        }
        match at["properties"].get(part) {
            Some(next) => at = next,
            None => return false,
        }
    }
    true
}

/// The file carries Foxglove's schemas whole (every field of every primitive, not only those
/// the lines use), each valid JSON titled with its name; the asv ones are valid JSON too.
#[test]
fn the_foxglove_schemas_are_the_published_ones_whole() {
    let bytes = file(3, START);
    let summary = summary(&bytes);
    let schemas: BTreeMap<&str, Value> = summary
        .schemas
        .values()
        .map(|s| {
            let v = serde_json::from_slice(&s.data).expect("the schema is JSON");
            (s.name.as_str(), v)
        })
        .collect();
    for (name, fields) in FIELDS {
        let s = &schemas[name];
        assert_eq!(s["title"], name);
        for f in fields {
            assert!(has(s, f), "{name}: no {f}");
        }
    }
    assert!(!has(
        &schemas["foxglove.SceneUpdate"],
        "entities.lines.no_such_field"
    ));
    assert!(has(&schemas["asv.State"], "psi"));
}
