//! Scenario files (TOML): the vessel, the initial state, the reference, both controllers and the
//! run's timing, validated completely before anything starts.
//!
//! Every refusal is one [`ScenarioError`] that names the file, the key and the reason, printed as
//! `file: key: reason`, so a user can fix the file without reading code.

use std::path::{Path, PathBuf};

use asv_controller::{ControllerConfig, ControllerKind, PaperController, PidConfig};
use asv_plant::{DisturbanceSpec, Plant, PlantOptions, VesselModel, VesselParams, VesselState};
use asv_reference::{Reference, Trajectory};

mod checks;
mod error;
mod file;
pub mod python;
mod remote;
mod words;

pub use error::ScenarioError;
pub use file::Failsafe;
use file::*;
pub use remote::{RemoteSettings, DEFAULT_LINK_TIMEOUT, LINK_TIMEOUT_LIMITS};
pub use words::MAX_FILE_BYTES;
use words::*;

/// Longest run, in ticks. 10,000,000 ticks are 27.8 h at the paper's 10 ms: longer than any
/// mission worth simulating in one go, and a bound on what a run keeps (one log record of about
/// 0.2 kB a tick, some 2 GiB at the limit) and on how long a lockstep or in-process run takes.
pub const MAX_TICKS_PER_RUN: u64 = 10_000_000;
/// Most RK4 sub-steps per tick. A plant step costs 0.2–0.8 µs in a release build (the
/// `plant_step` bench, idle to busy machine), so a tick of 1000 sub-steps takes under 1 ms:
/// inside a 10 ms tick, and far below the 500 ms after which lockstep declares a silent
/// controller hung (the plant's work must never look like the controller's hang; even a debug
/// build, ~0.14 ms a step, stays below it). Steps of dt/1000 are far shorter than any time
/// constant of the vessel.
pub const MAX_SUBSTEPS: i64 = 1000;
/// Shortest tick period, s: 0.1 ms is about the wake-up jitter of a Linux timer, below which a
/// realtime loop cannot keep time.
pub const MIN_DT: f64 = 1e-4;
/// Longest tick period, s: a zero-order hold of more than a second is no longer the paper's
/// sampled controller.
pub const MAX_DT: f64 = 1.0;
/// Most scheduled swaps in a run (`[[swap]]` and `--swap-at` together): each is a standby
/// controller process from tick 0 on.
pub const MAX_SCHEDULED_SWAPS: usize = 16;
/// Longest scenario `name`, characters: it names output folders (at most 255 bytes each).
pub const MAX_NAME_CHARS: usize = 64;
/// A scheduled swap comes at least this many ticks after tick 0: the same lead a requested
/// swap gets, so that the plant and the standby controller know of the switch, and the
/// standby has shadowed the active controller (warm connections and caches) before it comes.
pub const SWAP_LEAD_TICKS: u64 = 25;

/// A controller swap at a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScheduledSwap {
    /// First tick of the new controller.
    pub tick: u64,
    /// Its kind.
    pub kind: ControllerKind,
}

/// Realtime settings of a multi-process run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RealtimeSettings {
    /// The plant waits for `cmd_k` until this fraction of the tick period after `t_k`.
    pub command_deadline: f64,
    /// What the plant applies when the deadline passes.
    pub failsafe: Failsafe,
    /// A process may be restarted at most this many times within `restart_window`
    /// (systemd's `StartLimitBurst`); one more failure in the window ends the run.
    pub max_restarts: u32,
    /// The sliding window of the restart limit, s (systemd's `StartLimitIntervalSec`).
    pub restart_window: f64,
    /// A controller that has sent neither a command nor a heartbeat for this long is hung
    /// and is restarted, s. Deadline misses alone are counted, not punished.
    pub hang_timeout: f64,
}

/// A validated scenario: every number finite and in range, the model physical.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Scenario name (used in output folder names and `metrics.json`).
    pub name: String,
    /// Free text from the file.
    pub description: String,
    /// The file it came from.
    pub source: PathBuf,
    /// Tick period `T_s` in s.
    pub dt: f64,
    /// Run length in s.
    pub duration: f64,
    /// RK4 sub-steps per tick.
    pub substeps: u32,
    /// The vessel.
    pub vessel: VesselParams,
    /// State at tick 0.
    pub initial: VesselState,
    /// Environmental disturbance.
    pub disturbance: DisturbanceSpec,
    /// The reference path.
    pub trajectory: Trajectory,
    /// The controller `--controller` selects when not given.
    pub default_controller: ControllerKind,
    /// Both controllers' settings.
    pub controller: ControllerConfig,
    /// Realtime settings for `asv run`.
    pub realtime: RealtimeSettings,
    /// `[remote]`: the link to a controller on another host (`asv run --remote`).
    pub remote: RemoteSettings,
    /// Scheduled controller swaps, in tick order.
    pub swaps: Vec<ScheduledSwap>,
    /// The swaps as asked for, in the order given, to name one that a change rules out.
    requested: Vec<SwapOrigin>,
    model: VesselModel,
    /// The `[external]` tables, for the controllers that read them.
    external: toml::Table,
    /// The file's text (shared: scenarios are cloned per process handle).
    text: std::sync::Arc<str>,
}

impl Scenario {
    /// Reads and validates a scenario file: a regular file of at most [`MAX_FILE_BYTES`].
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let text = read_limited(path).map_err(|reason| ScenarioError {
            file: path.to_path_buf(),
            key: "(file)".into(),
            reason,
        })?;
        Self::parse(path, &text)
    }

    /// Parses and validates scenario text; `path` is only used in messages.
    pub fn parse(path: &Path, text: &str) -> Result<Scenario, ScenarioError> {
        let err = |key: &str, reason: String| ScenarioError {
            file: path.to_path_buf(),
            key: key.to_string(),
            reason,
        };
        let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            let key = match e.span() {
                Some(span) => {
                    let (line, col) = line_col(text, span.start);
                    format!("line {line}, column {col}")
                }
                None => "(syntax)".into(),
            };
            let message = e.message().trim().replace('\n', "; ");
            err(&key, format!("TOML syntax error: {message}"))
        })?;
        if let Some((key, value)) = first_non_finite(&toml::Value::Table(table.clone()), "") {
            return Err(err(&key, format!("must be a finite number, got {value}")));
        }
        for key in TAGGED_TABLES {
            untag(&mut table, key).map_err(|(key, reason)| err(&key, reason))?;
        }
        let tree = toml::Value::Table(table);
        let file: ScenarioFile = serde_path_to_error::deserialize(tree.clone()).map_err(|e| {
            let (key, reason) = plain_error(&tree, e.path(), e.inner().message());
            err(&key, reason)
        })?;
        let mut scenario = Self::validate(path, file)?;
        scenario.text = text.into();
        Ok(scenario)
    }

    /// The file's text as it was read: what a run folder keeps as `scenario.toml`.
    pub fn text(&self) -> &str {
        &self.text
    }

    fn validate(path: &Path, f: ScenarioFile) -> Result<Scenario, ScenarioError> {
        let check = checks::Check { path };
        check.name(&f.name)?;
        check.simulation(&f.simulation)?;
        let model = check.vessel(f.vessel)?;
        let disturbance = check.disturbance(f.disturbance)?;
        let trajectory = check.reference(f.reference)?;
        check.controller(&f.controller)?;
        check.realtime(&f.realtime, f.simulation.dt)?;
        let (swaps, requested) = check.swaps(&f.swap, &f.simulation)?;
        let (c, rt) = (&f.controller, &f.realtime);
        let remote = f.remote.validate(path, f.simulation.dt)?;
        Ok(Scenario {
            text: std::sync::Arc::from(""),
            name: f.name,
            description: f.description,
            source: path.to_path_buf(),
            dt: f.simulation.dt,
            duration: f.simulation.duration,
            substeps: u32::try_from(f.simulation.substeps)
                .expect("substeps was checked to be within 1..=MAX_SUBSTEPS"),
            vessel: f.vessel,
            initial: VesselState::new(f.initial.eta, f.initial.nu),
            disturbance,
            trajectory,
            default_controller: c.default,
            controller: ControllerConfig {
                pid: PidConfig {
                    dt: f.simulation.dt,
                    tau_max: c.tau_max,
                    derivative_bandwidth: c.derivative_bandwidth,
                    bumpless_time_constant: c.bumpless_time_constant,
                },
                gains: c.gains,
                fuzzy: c.fuzzy,
            },
            realtime: RealtimeSettings {
                command_deadline: rt.command_deadline,
                failsafe: rt.failsafe,
                max_restarts: u32::try_from(rt.max_restarts)
                    .expect("max_restarts was checked to be within 0..=MAX_RESTARTS_LIMIT"),
                restart_window: rt.restart_window,
                hang_timeout: rt.hang_timeout,
            },
            remote,
            swaps,
            requested,
            model,
            external: f.external,
        })
    }

    /// The settings table `[external.<name>]` of a controller this crate does not know,
    /// read as `T`: a user's law keeps its gains in the run's scenario file, refused like
    /// every other key (`file: external.<name>.<key>: reason`). A missing table is refused.
    pub fn external<T: serde::de::DeserializeOwned>(&self, name: &str) -> Result<T, ScenarioError> {
        let table_key = format!("external.{name}");
        let err = |key: String, reason: String| ScenarioError {
            file: self.source.clone(),
            key,
            reason,
        };
        let Some(table) = self.external.get(name) else {
            return Err(err(
                table_key,
                format!("missing table; the {name} controller reads its settings from it"),
            ));
        };
        serde_path_to_error::deserialize(table.clone()).map_err(|e| {
            let (key, reason) = plain_error(table, e.path(), e.inner().message());
            let key = if key == "(top level)" {
                table_key.clone()
            } else {
                format!("{table_key}.{key}")
            };
            err(key, reason)
        })
    }

    /// Adds swaps given as `S=KIND` on the command line (`--swap-at`), validated like the
    /// file's against the run as it stands (so apply `--duration` first).
    pub fn with_swaps(mut self, specs: &[String]) -> Result<Scenario, ScenarioError> {
        let err = |reason: String| ScenarioError {
            file: self.source.clone(),
            key: "--swap-at".into(),
            reason,
        };
        let total = self.requested.len() + specs.len();
        if total > MAX_SCHEDULED_SWAPS {
            return Err(err(format!(
                "{total} scheduled swaps with the scenario's [[swap]] entries; at most {MAX_SCHEDULED_SWAPS} per run (each is a standby controller process)"
            )));
        }
        let ticks = self.ticks();
        let end = format!("{} s", number(self.duration));
        for spec in specs {
            let (at_text, kind) = spec.split_once('=').ok_or_else(|| {
                err(format!(
                    "expected SECONDS=KIND (e.g. 30=fuzzy-pid), got {}",
                    quoted(spec)
                ))
            })?;
            let at: f64 = at_text.trim().parse().map_err(|_| {
                err(format!(
                    "expected a number of seconds before '=', got {}",
                    quoted(at_text)
                ))
            })?;
            if !(at.is_finite() && at > 0.0) {
                return Err(err(format!(
                    "the time must be a positive number of seconds, got {at}"
                )));
            }
            let kind = ControllerKind::from_name(kind.trim()).ok_or_else(|| {
                err(format!(
                    "expected one of \"pid\", \"fuzzy-pid\" after '=', got {}",
                    quoted(kind)
                ))
            })?;
            let origin = SwapOrigin::new(format!("--swap-at {spec}"), at, self.dt, kind);
            if let Some(reason) = origin.problem(self.dt, ticks, &end) {
                return Err(err(format!("{spec}: {reason}")));
            }
            self.requested.push(origin);
        }
        self.swaps = schedule(&self.requested).map_err(|t| {
            err(format!(
                "two swaps at the same tick {t}; give each its own time"
            ))
        })?;
        Ok(self)
    }

    /// The swaps that fall inside the run (a swap at or after the last tick never happens).
    pub fn swaps_in_run(&self) -> Vec<ScheduledSwap> {
        let ticks = self.ticks();
        self.swaps
            .iter()
            .copied()
            .filter(|s| s.tick > 0 && s.tick < ticks)
            .collect()
    }

    /// Overrides the run length (`--duration`), validated like the file's value; a scheduled
    /// swap the shorter run would leave out is refused, not dropped.
    pub fn with_duration(mut self, duration: f64) -> Result<Scenario, ScenarioError> {
        let err = |reason: String| ScenarioError {
            file: self.source.clone(),
            key: "--duration".into(),
            reason,
        };
        if !(duration.is_finite() && duration >= self.dt) {
            return Err(err(format!(
                "must be a finite number of seconds of at least one tick ({} s), got {duration}",
                self.dt
            )));
        }
        check_ticks(duration, self.dt).map_err(err)?;
        let ticks = ticks_of(duration, self.dt);
        let end = format!("--duration {} s", number(duration));
        for origin in &self.requested {
            if let Some(reason) = origin.problem(self.dt, ticks, &end) {
                return Err(err(format!("{}: {reason}", origin.key)));
            }
        }
        self.duration = duration;
        Ok(self)
    }

    /// The same scenario without its scheduled swaps (for runs that swap nothing).
    pub fn without_swaps(mut self) -> Scenario {
        self.requested.clear();
        self.swaps.clear();
        self
    }

    /// Number of ticks in the run: `round(duration / dt)`.
    pub fn ticks(&self) -> u64 {
        ticks_of(self.duration, self.dt)
    }

    /// Time of tick `k` in s. Computed as `k·dt` everywhere, so every process agrees bit for bit.
    pub fn time_of(&self, k: u64) -> f64 {
        k as f64 * self.dt
    }

    /// The vessel model (validated: `M` positive definite).
    pub fn model(&self) -> &VesselModel {
        &self.model
    }

    /// A plant at tick 0.
    pub fn plant(&self) -> Plant {
        Plant::new(
            self.model.clone(),
            self.initial,
            self.disturbance,
            PlantOptions {
                dt: self.dt,
                substeps: self.substeps,
            },
        )
    }

    /// The reference generator.
    pub fn reference(&self) -> Reference {
        Reference::new(self.trajectory)
    }

    /// A fresh controller of `kind`.
    pub fn controller(&self, kind: ControllerKind) -> PaperController {
        PaperController::new(kind, &self.controller)
    }
}

/// A scheduled swap as the user asked for it.
#[derive(Debug, Clone)]
struct SwapOrigin {
    /// `swap[i].at` or `--swap-at S=KIND`.
    key: String,
    /// Seconds.
    at: f64,
    /// `round(at / dt)`, unclamped (a huge `at` must not wrap).
    tick: f64,
    kind: ControllerKind,
}

impl SwapOrigin {
    fn new(key: String, at: f64, dt: f64, kind: ControllerKind) -> Self {
        Self {
            key,
            at,
            tick: (at / dt).round(),
            kind,
        }
    }

    /// Why this swap cannot happen in a run of `ticks` ticks (`end` says which run), if so.
    fn problem(&self, dt: f64, ticks: u64, end: &str) -> Option<String> {
        let (at, tick) = (number(self.at), number(self.tick));
        if self.tick < SWAP_LEAD_TICKS as f64 {
            Some(format!(
                "{at} s is tick {tick}; a scheduled swap must come at least {SWAP_LEAD_TICKS} ticks ({} s) after the start, so that the standby controller is ready and warm",
                number(SWAP_LEAD_TICKS as f64 * dt)
            ))
        } else if self.tick >= ticks as f64 {
            Some(format!(
                "{at} s is tick {tick}, after the run's last tick {} ({end}); a scheduled swap must come before the end",
                ticks - 1
            ))
        } else {
            None
        }
    }
}

/// The requested swaps by tick; `Err(tick)` if two share one.
fn schedule(requested: &[SwapOrigin]) -> Result<Vec<ScheduledSwap>, u64> {
    let mut swaps: Vec<_> = requested
        .iter()
        .map(|o| ScheduledSwap {
            // In 1..ticks: `problem` has been asked.
            tick: o.tick as u64,
            kind: o.kind,
        })
        .collect();
    swaps.sort_by_key(|s| s.tick);
    for w in swaps.windows(2) {
        if w[0].tick == w[1].tick {
            return Err(w[0].tick);
        }
    }
    Ok(swaps)
}

/// Ticks of a run: `round(duration / dt)`.
fn ticks_of(duration: f64, dt: f64) -> u64 {
    (duration / dt).round() as u64
}

/// Refuses a run longer than [`MAX_TICKS_PER_RUN`].
fn check_ticks(duration: f64, dt: f64) -> Result<(), String> {
    let ticks = (duration / dt).round();
    if ticks > MAX_TICKS_PER_RUN as f64 {
        return Err(format!(
            "{} s at dt {} s is {} ticks; at most {MAX_TICKS_PER_RUN} ticks per run",
            number(duration),
            number(dt),
            number(ticks)
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests;
