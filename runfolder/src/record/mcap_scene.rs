//! The 3-D panel's lines in `run.mcap`: a path kept to a bounded number of points however
//! long the run ([`PathPoints`]), and the `foxglove.SceneUpdate` that draws one.

use serde::Serialize;

/// At most this many points per line of the scene (the path is thinned to fit).
pub const MAX_SCENE_POINTS: usize = 20_000;
/// At most this many points in the track: it is republished while the run plays, so each
/// update stays small (the reference path, drawn once, keeps [`MAX_SCENE_POINTS`]).
pub const MAX_TRACK_POINTS: usize = 2_000;

/// A path sampled every `stride`-th tick, `stride` doubling (every other point dropped) when
/// the points would pass the bound: memory stays bounded without knowing the run's length,
/// and the same ticks give the same points whoever samples them (the live run and
/// `asv export` agree to the byte).
#[derive(Debug, Clone, PartialEq)]
pub struct PathPoints {
    points: Vec<[f64; 2]>,
    stride: u64,
    max: usize,
    /// The newest point and its tick, drawn as the line's end even between samples.
    last: Option<(u64, [f64; 2])>,
}

impl PathPoints {
    /// An empty path of at most `max` points (`max` ≥ 2) plus the newest one.
    pub fn new(max: usize) -> Self {
        Self {
            points: Vec::new(),
            stride: 1,
            max: max.max(2),
            last: None,
        }
    }

    /// Adds tick `k`'s point; ticks come in order from 0.
    pub fn push(&mut self, k: u64, p: [f64; 2]) {
        self.last = Some((k, p));
        if !k.is_multiple_of(self.stride) {
            return;
        }
        if self.points.len() >= self.max {
            let mut i = 0;
            self.points.retain(|_| {
                i += 1;
                i % 2 == 1
            });
            self.stride *= 2;
            if !k.is_multiple_of(self.stride) {
                return;
            }
        }
        self.points.push(p);
    }

    /// The points to draw: the samples, then the newest point if it is not one of them.
    pub fn line(&self) -> impl Iterator<Item = [f64; 2]> + '_ {
        let sampled_last = (self.points.len() as u64).saturating_sub(1) * self.stride;
        let extra = self
            .last
            .filter(|(k, _)| self.points.is_empty() || *k != sampled_last)
            .map(|(_, p)| p);
        self.points.iter().copied().chain(extra)
    }
}

/// `foxglove.SceneUpdate` with one line entity, every field of the schema present.
#[derive(Serialize)]
pub(super) struct LineScene<'a> {
    deletions: [(); 0],
    entities: [LineEntity<'a>; 1],
}

#[derive(Serialize)]
struct LineEntity<'a> {
    timestamp: Time,
    frame_id: &'static str,
    id: &'static str,
    lifetime: Time,
    frame_locked: bool,
    metadata: [(); 0],
    arrows: [(); 0],
    cubes: [(); 0],
    spheres: [(); 0],
    cylinders: [(); 0],
    lines: [Line<'a>; 1],
    triangles: [(); 0],
    texts: [(); 0],
    models: [(); 0],
}

#[derive(Serialize)]
struct Line<'a> {
    /// 0: LINE_STRIP.
    #[serde(rename = "type")]
    kind: u8,
    pose: Pose,
    thickness: f64,
    scale_invariant: bool,
    #[serde(serialize_with = "points")]
    points: &'a PathPoints,
    color: Color,
    colors: [(); 0],
    indices: [(); 0],
}

#[derive(Serialize)]
struct Color {
    r: f64,
    g: f64,
    b: f64,
    a: f64,
}

fn points<S: serde::Serializer>(p: &&PathPoints, s: S) -> Result<S::Ok, S::Error> {
    s.collect_seq(p.line().map(|[x, y]| Vector3 { x, y, z: 0.0 }))
}

impl<'a> LineScene<'a> {
    /// Entity `id` at `ns` (UTC), the path in frame `ned` as a line of colour `rgb`; it
    /// replaces the entity of the same id that the topic drew before.
    pub(super) fn new(
        id: &'static str,
        ns: u64,
        path: &'a PathPoints,
        [r, g, b]: [f64; 3],
    ) -> Self {
        Self {
            deletions: [],
            entities: [LineEntity {
                timestamp: Time::of(ns),
                frame_id: "ned",
                id,
                lifetime: Time::of(0),
                frame_locked: false,
                metadata: [],
                arrows: [],
                cubes: [],
                spheres: [],
                cylinders: [],
                lines: [Line {
                    kind: 0,
                    pose: Pose::identity(),
                    thickness: 2.0,
                    scale_invariant: true,
                    points: path,
                    color: Color { r, g, b, a: 1.0 },
                    colors: [],
                    indices: [],
                }],
                triangles: [],
                texts: [],
                models: [],
            }],
        }
    }
}

// Foxglove's common types, as structs: serialising them allocates nothing.

#[derive(Serialize)]
pub(super) struct Time {
    sec: u64,
    nsec: u32,
}

impl Time {
    pub(super) fn of(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

#[derive(Serialize)]
pub(super) struct Vector3 {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) z: f64,
}

#[derive(Serialize)]
pub(super) struct Quaternion {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) z: f64,
    pub(super) w: f64,
}

#[derive(Serialize)]
pub(super) struct Pose {
    pub(super) position: Vector3,
    pub(super) orientation: Quaternion,
}

impl Pose {
    /// At the origin, unrotated.
    pub(super) fn identity() -> Self {
        Self {
            position: Vector3 {
                x: 0.0,
                y: 0.0,
                z: 0.0,
            },
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// However many ticks, the points stay within the bound, evenly spaced, and the line
    /// ends at the newest point.
    #[test]
    fn a_long_path_stays_bounded_and_ends_at_the_newest_point() {
        let mut p = PathPoints::new(8);
        for k in 0..1000 {
            p.push(k, [k as f64, 0.0]);
            assert!(p.points.len() <= 8, "tick {k}");
        }
        let xs: Vec<f64> = p.line().map(|[x, _]| x).collect();
        assert_eq!(
            xs,
            [0.0, 128.0, 256.0, 384.0, 512.0, 640.0, 768.0, 896.0, 999.0]
        );
        let mut short = PathPoints::new(8);
        for k in 0..3 {
            short.push(k, [k as f64, 1.0]);
        }
        assert_eq!(short.line().count(), 3);
    }
}
