//! `run.mcap`: a run for Foxglove, rerun and the MCAP tools — the one definition of its
//! channels, written row by row as the log is (or from a finished folder by `asv export`).
//!
//! Every message is JSON with a JSON Schema (Foxglove's own, whole, for `foxglove.*`), so
//! Foxglove plots every field without a plugin; chunks are zstd-compressed. Log and publish
//! times are wall-clock: tick 0's UTC ([`McapOptions::start_utc_ns`], given by the caller so
//! that the writer stays pure) plus `t_k = k·dt`, so that Foxglove shows the run's date; the
//! tick clock stays in the messages (`tick`, `t`). Channels:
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
//! | `/asv/scene` | `foxglove.SceneUpdate` | once, at tick 0: the whole reference path as a line |
//! | `/asv/track` | `foxglove.SceneUpdate` | the track so far as a line, every [`track_every`] ticks and at the end |
//! | `/tf` | `foxglove.FrameTransform` | once, at tick 0: `world` (z up) → `ned` (the model's frame) |
//!
//! The track has a topic of its own because Foxglove, on a seek, shows each topic's latest
//! message: the reference path, alone on `/asv/scene`, stays drawn wherever one seeks.
//!
//! Poses are in frame `ned` (x north, y east, z down; ψ about z), which `/tf` places in
//! Foxglove's z-up `world` so that the 3-D panel draws the path as seen from above.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use serde::Serialize;
use serde_json::json;

use super::mcap_scene::{LineScene, Pose, Quaternion, Time, Vector3};
pub use super::mcap_scene::{PathPoints, MAX_TRACK_POINTS};
use super::tick::TickRecord;
use super::timing_csv::verdict_word;
use super::timing_csv::TickTiming;

/// The file's name in a run folder.
pub const RUN_MCAP: &str = "run.mcap";
pub use super::mcap_scene::MAX_SCENE_POINTS;
/// About this many updates of the track over a run: the 3-D panel follows the vessel while
/// the file stays small (each update repeats the whole track).
pub const TRACK_UPDATES: u64 = 100;

/// Ticks between two updates of `/asv/track` in a run of `planned` ticks.
pub fn track_every(planned: u64) -> u64 {
    planned.div_ceil(TRACK_UPDATES).max(1)
}

/// The topics in the order their channels are added.
pub const TOPICS: [&str; 10] = [
    "/asv/state",
    "/asv/reference",
    "/asv/command",
    "/asv/applied",
    "/asv/timing",
    "/asv/pose",
    "/asv/reference_pose",
    "/asv/scene",
    "/asv/track",
    "/tf",
];

/// What `run.mcap` takes besides the rows: given by the caller, so that the same input gives
/// the same bytes (no clock is read here).
#[derive(Debug, Clone, PartialEq)]
pub struct McapOptions {
    /// Tick 0's UTC in ns since the Unix epoch: every log time is this plus `t_k`.
    pub start_utc_ns: u64,
    /// The ticks the run plans: paces the track's updates ([`track_every`]).
    pub planned: u64,
    /// The reference path in `ned` (x, y of `η_ref(t_k)` for every tick, pushed in order),
    /// drawn whole at tick 0.
    pub reference_path: PathPoints,
}

impl McapOptions {
    /// A reference path of at most [`MAX_SCENE_POINTS`] points, to fill tick by tick.
    pub fn reference_points() -> PathPoints {
        PathPoints::new(MAX_SCENE_POINTS)
    }
}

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

/// Foxglove's schemas as it publishes them (foxglove-sdk's `schemas/jsonschema/`, copied byte
/// for byte at its commit ca8a1ced7 of 2026-08-17), kept whole: a reader that checks messages
/// against them, or lists their fields, sees what Foxglove does.
pub const FOXGLOVE_SCHEMAS: [(&str, &str); 3] = [
    (
        "foxglove.PoseInFrame",
        include_str!("schemas/PoseInFrame.json"),
    ),
    (
        "foxglove.SceneUpdate",
        include_str!("schemas/SceneUpdate.json"),
    ),
    (
        "foxglove.FrameTransform",
        include_str!("schemas/FrameTransform.json"),
    ),
];

fn foxglove(name: &'static str) -> (&'static str, Vec<u8>) {
    let (_, text) = FOXGLOVE_SCHEMAS
        .iter()
        .find(|(n, _)| *n == name)
        .expect("a published schema");
    (name, text.as_bytes().to_vec())
}

/// The schemas of `asv.*` channels, and Foxglove's own for the 3-D panel.
fn schema(topic: &str) -> (&'static str, Vec<u8>) {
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
        "/asv/pose" | "/asv/reference_pose" => foxglove("foxglove.PoseInFrame"),
        "/asv/scene" | "/asv/track" => foxglove("foxglove.SceneUpdate"),
        _ => foxglove("foxglove.FrameTransform"),
    }
}

/// The latencies of `asv.Timing`, as `timing.csv` names them.
const TIMING_FIELDS: [&str; 5] = [
    "wake_lateness_ns",
    "state_to_controller_ns",
    "compute_ns",
    "command_to_plant_ns",
    "state_to_cmd_ns",
];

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
    start_ns: u64,
    /// The vessel's track so far, bounded ([`MAX_TRACK_POINTS`]).
    track: PathPoints,
    track_every: u64,
    /// The last row's tick and log time, and whether `/asv/track` has drawn it.
    last: Option<(u64, u64, bool)>,
}

impl<W: Write + Seek> McapLog<W> {
    /// Starts the file: the header, every schema and channel, then at tick 0's time the
    /// `world → ned` transform and the whole reference path.
    pub fn new(out: W, options: &McapOptions) -> Result<Self, McapError> {
        // zstd in this thread: no worker threads beside the control loop, and the same bytes
        // on every machine.
        let write = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0);
        let mut writer = write.create(out)?;
        let mut channels = BTreeMap::new();
        for topic in TOPICS {
            let (name, data) = schema(topic);
            let schema_id = writer.add_schema(name, "jsonschema", &data)?;
            let id = writer.add_channel(schema_id, topic, "json", &BTreeMap::new())?;
            channels.insert(topic, id);
        }
        let start = options.start_utc_ns;
        let mut log = Self {
            writer,
            channels,
            sequence: 0,
            buf: Vec::with_capacity(1024),
            start_ns: start,
            track: PathPoints::new(MAX_TRACK_POINTS),
            track_every: track_every(options.planned),
            last: None,
        };
        // NED (x north, y east, z down) in z-up ENU: a half turn about (1, 1, 0)/√2.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        log.message(
            "/tf",
            start,
            &json!({
                "timestamp": Time::of(start),
                "parent_frame_id": "world",
                "child_frame_id": "ned",
                "translation": {"x": 0.0, "y": 0.0, "z": 0.0},
                "rotation": {"x": h, "y": h, "z": 0.0, "w": 0.0},
            }),
        )?;
        let path = LineScene::new("reference", start, &options.reference_path, REFERENCE_RGB);
        log.message("/asv/scene", start, &path)?;
        Ok(log)
    }

    fn message(&mut self, topic: &str, ns: u64, value: &impl Serialize) -> Result<(), McapError> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, value)?;
        self.write(topic, ns)
    }

    /// Writes `buf` as the next message of `topic` at `ns`.
    fn write(&mut self, topic: &str, ns: u64) -> Result<(), McapError> {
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

    /// The messages of one row of the log (and its timing, if it has one), at tick 0's UTC
    /// plus `t_k`; every [`track_every`] ticks, the track so far.
    pub fn push(&mut self, r: &TickRecord) -> Result<(), McapError> {
        let ns = self.start_ns.saturating_add((r.t * 1e9).round() as u64);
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
        self.track.push(r.k, [x, y]);
        let drawn = r.k.is_multiple_of(self.track_every);
        if drawn {
            self.draw_track(ns)?;
        }
        self.last = Some((r.k, ns, drawn));
        Ok(())
    }

    fn draw_track(&mut self, ns: u64) -> Result<(), McapError> {
        let scene = LineScene::new("track", ns, &self.track, TRACK_RGB);
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, &scene)?;
        self.write("/asv/track", ns)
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

    /// The whole track (unless the last row drew it), the summary, and the writer back.
    pub fn finish(mut self) -> Result<W, McapError> {
        if let Some((_, ns, false)) = self.last {
            self.draw_track(ns)?;
        }
        self.writer.finish()?;
        Ok(self.writer.into_inner())
    }
}

/// The reference path's colour (green) and the track's (blue).
const REFERENCE_RGB: [f64; 3] = [0.1, 0.7, 0.2];
const TRACK_RGB: [f64; 3] = [0.1, 0.4, 0.9];

#[cfg(test)]
mod tests;
