//! `run.mcap`: a run for Foxglove, rerun and the MCAP tools — the one definition of its
//! channels, written row by row as the log is (or from a finished folder by `asv export`).
//!
//! Every message is JSON with a JSON Schema, so Foxglove plots every field without a plugin.
//! Log and publish times are the tick clock, `t_k = k·dt` in ns from 0. Channels:
//!
//! | topic | schema | per tick |
//! | --- | --- | --- |
//! | `/asv/state` | `asv.State` | `η`, `ν` at `t_k` |
//! | `/asv/reference` | `asv.Reference` | `η_ref(t_k)` and the error `e` |
//! | `/asv/command` | `asv.Command` | `τ_k`, its nine gains and the controller instance |
//! | `/asv/applied` | `asv.Applied` | what the plant did (`asv run` only) |
//! | `/asv/timing` | `asv.Timing` | the tick's latencies in ns (`asv run` only) |
//! | `/asv/pose` | `foxglove.PoseInFrame` | the vessel's pose, for the 3-D panel |
//! | `/asv/reference_pose` | `foxglove.PoseInFrame` | the reference pose |
//! | `/asv/scene` | `foxglove.SceneUpdate` | once, at the end: the reference path and the track as lines |
//! | `/tf` | `foxglove.FrameTransform` | once, at 0: `world` (z up) → `ned` (the model's frame) |
//!
//! Poses are in frame `ned` (x north, y east, z down; ψ about z), which `/tf` places in
//! Foxglove's z-up `world` so that the 3-D panel draws the path as seen from above.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use serde::Serialize;
use serde_json::json;

use super::tick::TickRecord;
use super::timing_csv::verdict_word;
use super::timing_csv::TickTiming;

/// The file's name in a run folder.
pub const RUN_MCAP: &str = "run.mcap";
/// At most this many points per line of the scene (the path is subsampled to fit).
pub const MAX_SCENE_POINTS: usize = 20_000;

/// The topics in the order their channels are added.
pub const TOPICS: [&str; 9] = [
    "/asv/state",
    "/asv/reference",
    "/asv/command",
    "/asv/applied",
    "/asv/timing",
    "/asv/pose",
    "/asv/reference_pose",
    "/asv/scene",
    "/tf",
];

/// Why `run.mcap` could not be written: the writer's own I/O error kept whole (so that a
/// full disk says `No space left on device`, not the MCAP crate's generic words).
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    /// Writing the output failed.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// Anything else the MCAP or JSON encoders refused.
    #[error("{0}")]
    Encode(String),
}

impl McapError {
    /// As an I/O error: the writer's own, or one that carries the message.
    pub fn into_io(self) -> std::io::Error {
        match self {
            Self::Io(e) => e,
            Self::Encode(m) => std::io::Error::other(m),
        }
    }
}

impl From<mcap::McapError> for McapError {
    fn from(e: mcap::McapError) -> Self {
        match e {
            mcap::McapError::Io(e) => Self::Io(e),
            e => Self::Encode(e.to_string()),
        }
    }
}

impl From<serde_json::Error> for McapError {
    fn from(e: serde_json::Error) -> Self {
        Self::Encode(e.to_string())
    }
}

/// A number field of a JSON Schema.
fn numbers(fields: &[&str]) -> serde_json::Map<String, serde_json::Value> {
    fields
        .iter()
        .map(|f| (f.to_string(), json!({"type": "number"})))
        .collect()
}

fn object(title: &str, properties: serde_json::Map<String, serde_json::Value>) -> Vec<u8> {
    serde_json::to_vec(&json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": properties,
    }))
    .expect("a schema serialises")
}

const GAINS: [&str; 9] = [
    "kp_x", "ki_x", "kd_x", "kp_y", "ki_y", "kd_y", "kp_psi", "ki_psi", "kd_psi",
];

/// The schemas of `asv.*` channels, and Foxglove's own for the 3-D panel.
fn schema(topic: &str) -> (&'static str, Vec<u8>) {
    let time = json!({"type": "object", "properties": {
        "sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0}}});
    let vector3 = json!({"type": "object", "properties": numbers(&["x", "y", "z"])});
    let quaternion = json!({"type": "object", "properties": numbers(&["x", "y", "z", "w"])});
    let pose =
        json!({"type": "object", "properties": {"position": vector3, "orientation": quaternion}});
    match topic {
        "/asv/state" => (
            "asv.State",
            object(
                "asv.State",
                numbers(&["tick", "t", "x", "y", "psi", "u", "v", "r"]),
            ),
        ),
        "/asv/reference" => (
            "asv.Reference",
            object(
                "asv.Reference",
                numbers(&[
                    "tick", "t", "x_ref", "y_ref", "psi_ref", "e_x", "e_y", "e_psi",
                ]),
            ),
        ),
        "/asv/command" => {
            let mut p = numbers(&["tick", "t", "tau_x", "tau_y", "tau_psi"]);
            p.extend(numbers(&GAINS));
            p.insert("controller".into(), json!({"type": "string"}));
            ("asv.Command", object("asv.Command", p))
        }
        "/asv/applied" => {
            let mut p = numbers(&["tick", "t", "epoch"]);
            p.insert(
                "verdict".into(),
                json!({"type": "string", "enum": ["applied", "deadline-miss", "rejected", "skipped"]}),
            );
            ("asv.Applied", object("asv.Applied", p))
        }
        "/asv/timing" => {
            let mut p = numbers(&["tick", "t"]);
            for f in TIMING_FIELDS {
                p.insert(f.into(), json!({"type": ["number", "null"]}));
            }
            ("asv.Timing", object("asv.Timing", p))
        }
        "/asv/pose" | "/asv/reference_pose" => {
            let mut p = serde_json::Map::new();
            p.insert("timestamp".into(), time);
            p.insert("frame_id".into(), json!({"type": "string"}));
            p.insert("pose".into(), pose);
            ("foxglove.PoseInFrame", object("foxglove.PoseInFrame", p))
        }
        "/asv/scene" => scene_schema(time, pose),
        _ => {
            let mut p = serde_json::Map::new();
            p.insert("timestamp".into(), time);
            p.insert("parent_frame_id".into(), json!({"type": "string"}));
            p.insert("child_frame_id".into(), json!({"type": "string"}));
            p.insert("translation".into(), vector3);
            p.insert("rotation".into(), quaternion);
            (
                "foxglove.FrameTransform",
                object("foxglove.FrameTransform", p),
            )
        }
    }
}

/// `foxglove.SceneUpdate`, as far as the path's lines use it.
fn scene_schema(time: serde_json::Value, pose: serde_json::Value) -> (&'static str, Vec<u8>) {
    let point = json!({"type": "object", "properties": numbers(&["x", "y", "z"])});
    let color = json!({"type": "object", "properties": numbers(&["r", "g", "b", "a"])});
    let line = json!({"type": "object", "properties": {
        "type": {"type": "integer"}, "pose": pose, "thickness": {"type": "number"},
        "scale_invariant": {"type": "boolean"}, "points": {"type": "array", "items": point},
        "color": color, "colors": {"type": "array", "items": color},
        "indices": {"type": "array", "items": {"type": "integer"}}}});
    let entity = json!({"type": "object", "properties": {
        "timestamp": time, "frame_id": {"type": "string"}, "id": {"type": "string"},
        "lifetime": time, "frame_locked": {"type": "boolean"},
        "lines": {"type": "array", "items": line}}});
    let mut p = serde_json::Map::new();
    p.insert("deletions".into(), json!({"type": "array"}));
    p.insert("entities".into(), json!({"type": "array", "items": entity}));
    ("foxglove.SceneUpdate", object("foxglove.SceneUpdate", p))
}

/// The latencies of `asv.Timing`, as `timing.csv` names them.
const TIMING_FIELDS: [&str; 5] = [
    "wake_lateness_ns",
    "state_to_controller_ns",
    "compute_ns",
    "command_to_plant_ns",
    "state_to_cmd_ns",
];

#[derive(Serialize)]
struct Time {
    sec: u64,
    nsec: u32,
}

impl Time {
    fn of(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

// The per-tick messages, as structs: serialising them allocates nothing.

#[derive(Serialize)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize)]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Serialize)]
struct Pose {
    position: Vector3,
    orientation: Quaternion,
}

/// `foxglove.PoseInFrame`.
#[derive(Serialize)]
struct PoseInFrame {
    timestamp: Time,
    frame_id: &'static str,
    pose: Pose,
}

impl PoseInFrame {
    /// The pose `[x, y, ψ]` in `ned`: ψ is a rotation about z (down).
    fn ned(ns: u64, [x, y, psi]: [f64; 3]) -> Self {
        Self {
            timestamp: Time::of(ns),
            frame_id: "ned",
            pose: Pose {
                position: Vector3 { x, y, z: 0.0 },
                orientation: Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: (psi / 2.0).sin(),
                    w: (psi / 2.0).cos(),
                },
            },
        }
    }
}

#[derive(Serialize)]
struct State {
    tick: u64,
    t: f64,
    x: f64,
    y: f64,
    psi: f64,
    u: f64,
    v: f64,
    r: f64,
}

#[derive(Serialize)]
struct Reference {
    tick: u64,
    t: f64,
    x_ref: f64,
    y_ref: f64,
    psi_ref: f64,
    e_x: f64,
    e_y: f64,
    e_psi: f64,
}

#[derive(Serialize)]
struct CommandMessage {
    tick: u64,
    t: f64,
    tau_x: f64,
    tau_y: f64,
    tau_psi: f64,
    kp_x: f64,
    ki_x: f64,
    kd_x: f64,
    kp_y: f64,
    ki_y: f64,
    kd_y: f64,
    kp_psi: f64,
    ki_psi: f64,
    kd_psi: f64,
    #[serde(serialize_with = "display")]
    controller: super::ControllerLabel,
}

fn display<S: serde::Serializer>(v: &impl std::fmt::Display, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(v)
}

#[derive(Serialize)]
struct Applied {
    tick: u64,
    t: f64,
    verdict: &'static str,
    epoch: u32,
}

#[derive(Serialize)]
struct TimingMessage {
    tick: u64,
    t: f64,
    wake_lateness_ns: Option<u64>,
    state_to_controller_ns: Option<u64>,
    compute_ns: Option<u64>,
    command_to_plant_ns: Option<u64>,
    state_to_cmd_ns: Option<u64>,
}

impl<W: Write + Seek> std::fmt::Debug for McapLog<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapLog")
            .field("messages", &self.sequence)
            .finish_non_exhaustive()
    }
}

/// `run.mcap` as it grows: one message per channel per tick.
pub struct McapLog<W: Write + Seek> {
    writer: mcap::Writer<W>,
    channels: BTreeMap<&'static str, u16>,
    sequence: u32,
    buf: Vec<u8>,
    /// Every `stride`-th point of the reference and of the track, for the scene.
    path: Vec<[f64; 2]>,
    track: Vec<[f64; 2]>,
    stride: u64,
    last_ns: u64,
}

impl<W: Write + Seek> McapLog<W> {
    /// Starts the file for a run of `planned` ticks: the header, every schema and channel,
    /// and the `world → ned` transform.
    pub fn new(out: W, planned: u64) -> Result<Self, McapError> {
        let mut writer = mcap::Writer::new(out)?;
        let mut channels = BTreeMap::new();
        for topic in TOPICS {
            let (name, data) = schema(topic);
            let schema_id = writer.add_schema(name, "jsonschema", &data)?;
            let id = writer.add_channel(schema_id, topic, "json", &BTreeMap::new())?;
            channels.insert(topic, id);
        }
        let mut log = Self {
            writer,
            channels,
            sequence: 0,
            buf: Vec::with_capacity(1024),
            path: Vec::new(),
            track: Vec::new(),
            stride: planned.div_ceil(MAX_SCENE_POINTS as u64).max(1),
            last_ns: 0,
        };
        // NED (x north, y east, z down) in z-up ENU: a half turn about (1, 1, 0)/√2.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        log.message(
            "/tf",
            0,
            &json!({
                "timestamp": Time::of(0),
                "parent_frame_id": "world",
                "child_frame_id": "ned",
                "translation": {"x": 0.0, "y": 0.0, "z": 0.0},
                "rotation": {"x": h, "y": h, "z": 0.0, "w": 0.0},
            }),
        )?;
        Ok(log)
    }

    fn message(&mut self, topic: &str, ns: u64, value: &impl Serialize) -> Result<(), McapError> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, value)?;
        let channel_id = self.channels[topic];
        self.sequence = self.sequence.wrapping_add(1);
        self.writer.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id,
                sequence: self.sequence,
                log_time: ns,
                publish_time: ns,
            },
            &self.buf,
        )?;
        Ok(())
    }

    /// The messages of one row of the log (and its timing, if it has one), at the tick clock's
    /// `t_k` in ns.
    pub fn push(&mut self, r: &TickRecord) -> Result<(), McapError> {
        let ns = (r.t * 1e9).round() as u64;
        self.last_ns = ns;
        let (tick, t) = (r.k, r.t);
        let [x, y, psi] = r.eta;
        let [u, v, rr] = r.nu;
        let state = State {
            tick,
            t,
            x,
            y,
            psi,
            u,
            v,
            r: rr,
        };
        self.message("/asv/state", ns, &state)?;
        let [x_ref, y_ref, psi_ref] = r.eta_ref;
        let [e_x, e_y, e_psi] = r.error;
        let reference = Reference {
            tick,
            t,
            x_ref,
            y_ref,
            psi_ref,
            e_x,
            e_y,
            e_psi,
        };
        self.message("/asv/reference", ns, &reference)?;
        let [tau_x, tau_y, tau_psi] = r.tau;
        let [kp_x, ki_x, kd_x, kp_y, ki_y, kd_y, kp_psi, ki_psi, kd_psi] = r.gains;
        let command = CommandMessage {
            tick,
            t,
            tau_x,
            tau_y,
            tau_psi,
            kp_x,
            ki_x,
            kd_x,
            kp_y,
            ki_y,
            kd_y,
            kp_psi,
            ki_psi,
            kd_psi,
            controller: r.controller,
        };
        self.message("/asv/command", ns, &command)?;
        if let Some(timing) = &r.timing {
            self.timing(ns, t, timing)?;
        }
        self.message("/asv/pose", ns, &PoseInFrame::ned(ns, r.eta))?;
        self.message("/asv/reference_pose", ns, &PoseInFrame::ned(ns, r.eta_ref))?;
        if r.k.is_multiple_of(self.stride) && self.path.len() < MAX_SCENE_POINTS {
            self.path.push([x_ref, y_ref]);
            self.track.push([x, y]);
        }
        Ok(())
    }

    fn timing(&mut self, ns: u64, t: f64, timing: &TickTiming) -> Result<(), McapError> {
        let applied = Applied {
            tick: timing.tick,
            t,
            verdict: verdict_word(timing.verdict),
            epoch: timing.epoch,
        };
        self.message("/asv/applied", ns, &applied)?;
        let m = TimingMessage {
            tick: timing.tick,
            t,
            wake_lateness_ns: timing.wake_lateness_ns,
            state_to_controller_ns: timing.state_to_controller_ns,
            compute_ns: timing.compute_ns,
            command_to_plant_ns: timing.command_to_plant_ns,
            state_to_cmd_ns: timing.state_to_cmd_ns,
        };
        self.message("/asv/timing", ns, &m)
    }

    /// The scene (the reference path in green, the track in blue, at the last tick's time so
    /// that both are whole when drawn), the summary, and the writer back.
    pub fn finish(mut self) -> Result<W, McapError> {
        let ns = self.last_ns;
        let line = |id: &str, points: &[[f64; 2]], rgb: [f64; 3]| {
            json!({
                "timestamp": Time::of(ns), "frame_id": "ned", "id": id,
                "lifetime": Time::of(0), "frame_locked": false, "metadata": [],
                "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "triangles": [],
                "texts": [], "models": [],
                "lines": [{
                    "type": 0,
                    "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                             "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
                    "thickness": 2.0, "scale_invariant": true,
                    "points": points.iter().map(|[x, y]| json!({"x": x, "y": y, "z": 0.0})).collect::<Vec<_>>(),
                    "color": {"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": 1.0},
                    "colors": [], "indices": [],
                }],
            })
        };
        let scene = json!({
            "deletions": [],
            "entities": [
                line("reference", &self.path, [0.1, 0.7, 0.2]),
                line("track", &self.track, [0.1, 0.4, 0.9]),
            ],
        });
        self.message("/asv/scene", ns, &scene)?;
        self.writer.finish()?;
        Ok(self.writer.into_inner())
    }
}
