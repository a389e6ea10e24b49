//! The scenario file's tables as serde reads them, before validation: the one definition of
//! what a scenario file may contain.

use asv_controller::{ControllerKind, FuzzyConfig, Gains};
use asv_plant::{DisturbanceSpec, VesselParams};
use asv_reference::Trajectory;
use serde::Deserialize;

/// What happens on a missed command deadline in realtime mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Failsafe {
    /// Keep applying the last accepted command.
    #[default]
    Hold,
    /// Apply zero force and moment.
    Zero,
}

/// The `[simulation]` table.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SimulationFile {
    pub(super) dt: f64,
    pub(super) duration: f64,
    /// Signed, so that a negative count is refused in words (see [`MAX_SUBSTEPS`]).
    #[serde(default = "one")]
    pub(super) substeps: i64,
}

pub(super) fn default_bumpless() -> f64 {
    1.0
}

pub(super) fn one() -> i64 {
    1
}

/// The `[initial]` table.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct InitialFile {
    pub(super) eta: [f64; 3],
    pub(super) nu: [f64; 3],
}

/// The `[controller]` table.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ControllerFile {
    pub(super) default: ControllerKind,
    pub(super) tau_max: [f64; 3],
    pub(super) derivative_bandwidth: f64,
    #[serde(default = "default_bumpless")]
    pub(super) bumpless_time_constant: f64,
    pub(super) gains: Gains,
    pub(super) fuzzy: FuzzyConfig,
}

/// The `[realtime]` table (multi-process runs only; defaults are the SPEC's).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RealtimeFile {
    #[serde(default = "default_deadline_fraction")]
    pub(super) command_deadline: f64,
    #[serde(default)]
    pub(super) failsafe: Failsafe,
    /// Signed, so that a negative count is refused in words.
    #[serde(default = "default_max_restarts")]
    pub(super) max_restarts: i64,
    #[serde(default = "default_restart_window")]
    pub(super) restart_window: f64,
    #[serde(default = "default_hang_timeout")]
    pub(super) hang_timeout: f64,
}

pub(super) fn default_deadline_fraction() -> f64 {
    0.8
}

pub(super) fn default_max_restarts() -> i64 {
    5
}

pub(super) fn default_restart_window() -> f64 {
    60.0
}

pub(super) fn default_hang_timeout() -> f64 {
    1.0
}

/// Upper bounds of the restart policy and the hang timeout (documented in `docs/`).
pub const MAX_RESTARTS_LIMIT: i64 = 1000;
/// Longest `realtime.restart_window` accepted, s (one day).
pub const RESTART_WINDOW_LIMIT: f64 = 86_400.0;
/// Longest `realtime.hang_timeout` accepted, s.
pub const HANG_TIMEOUT_LIMIT: f64 = 60.0;

impl Default for RealtimeFile {
    fn default() -> Self {
        Self {
            command_deadline: default_deadline_fraction(),
            failsafe: Failsafe::Hold,
            max_restarts: default_max_restarts(),
            restart_window: default_restart_window(),
            hang_timeout: default_hang_timeout(),
        }
    }
}

/// The whole file, as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ScenarioFile {
    pub(super) name: String,
    #[serde(default)]
    pub(super) description: String,
    pub(super) simulation: SimulationFile,
    pub(super) vessel: VesselParams,
    pub(super) initial: InitialFile,
    #[serde(default)]
    pub(super) disturbance: Option<DisturbanceFile>,
    pub(super) reference: TrajectoryFile,
    pub(super) controller: ControllerFile,
    #[serde(default)]
    pub(super) realtime: RealtimeFile,
    #[serde(default)]
    pub(super) swap: Vec<SwapFile>,
    #[serde(default)]
    pub(super) remote: super::remote::RemoteFile,
    /// `[external.<controller>]`: settings of controllers this crate does not know (a user's
    /// law reads its own table with [`super::Scenario::external`]).
    #[serde(default)]
    pub(super) external: toml::Table,
}

/// `[reference]` as [`untag`] rewrites it: serde reads the library's `kind`-tagged form only
/// through a buffer that loses the path of every key inside, so errors would name `reference`
/// instead of `reference.radius`.
#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub(super) enum TrajectoryFile {
    Circle {
        center: [f64; 2],
        radius: f64,
        omega: f64,
        phase: f64,
    },
    Lemniscate {
        center: [f64; 2],
        a: f64,
        omega: f64,
        phase: f64,
    },
}

impl From<TrajectoryFile> for Trajectory {
    fn from(t: TrajectoryFile) -> Self {
        match t {
            TrajectoryFile::Circle {
                center,
                radius,
                omega,
                phase,
            } => Trajectory::Circle {
                center,
                radius,
                omega,
                phase,
            },
            TrajectoryFile::Lemniscate {
                center,
                a,
                omega,
                phase,
            } => Trajectory::Lemniscate {
                center,
                a,
                omega,
                phase,
            },
        }
    }
}

/// `[disturbance]` as [`untag`] rewrites it (see [`TrajectoryFile`]).
#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub(super) enum DisturbanceFile {
    None {},
    Constant {
        value: [f64; 3],
    },
    Sinusoid {
        amplitude: [f64; 3],
        frequency: [f64; 3],
        phase: [f64; 3],
    },
    GaussMarkov {
        time_constant: [f64; 3],
        sigma: [f64; 3],
        #[serde(default)]
        mean: [f64; 3],
        seed: u64,
    },
    Waves {
        hs: f64,
        tp: f64,
        #[serde(default = "default_gamma")]
        gamma: f64,
        gain: [f64; 3],
        #[serde(default = "default_components")]
        components: i64,
        seed: u64,
    },
}

fn default_gamma() -> f64 {
    asv_plant::DEFAULT_GAMMA
}

fn default_components() -> i64 {
    i64::from(asv_plant::DEFAULT_WAVE_COMPONENTS)
}

impl From<DisturbanceFile> for DisturbanceSpec {
    fn from(d: DisturbanceFile) -> Self {
        match d {
            DisturbanceFile::None {} => DisturbanceSpec::None,
            DisturbanceFile::Constant { value } => DisturbanceSpec::Constant { value },
            DisturbanceFile::Sinusoid {
                amplitude,
                frequency,
                phase,
            } => DisturbanceSpec::Sinusoid {
                amplitude,
                frequency,
                phase,
            },
            DisturbanceFile::GaussMarkov {
                time_constant,
                sigma,
                mean,
                seed,
            } => DisturbanceSpec::GaussMarkov {
                time_constant,
                sigma,
                mean,
                seed,
            },
            DisturbanceFile::Waves {
                hs,
                tp,
                gamma,
                gain,
                components,
                seed,
            } => DisturbanceSpec::Waves {
                hs,
                tp,
                gamma,
                gain,
                // Checked against the limit before this conversion (scenario validation).
                components: u32::try_from(components.clamp(1, 1 << 16)).unwrap_or(1),
                seed,
            },
        }
    }
}

/// The tables tagged by `kind`, which [`untag`] rewrites.
pub(super) const TAGGED_TABLES: [&str; 2] = ["reference", "disturbance"];

/// One `[[swap]]` entry: at `at` seconds, `controller` takes over.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SwapFile {
    pub(super) at: f64,
    pub(super) controller: ControllerKind,
}
