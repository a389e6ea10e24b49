//! The paper's trajectory-tracking controllers (SPEC §2): a PID and a Mamdani Fuzzy-PID that
//! retunes the same PID's gains every tick.
//!
//! Pure: no I/O, no clock. The in-process simulation and the `asv-controller` process call the
//! same [`Controller::step`]. The dynamic state is a plain [`PidState`] so that a new controller
//! instance can take it over (hot-swap) and continue without a bump.

pub mod fuzzy;
pub mod law;
pub mod paper;
pub mod pid;

pub use fuzzy::{FuzzyConfig, RuleBases, RuleTable, Term};
pub use law::{is_valid_name, ControlInput, Controller, Handover, Predecessor, MAX_NAME_LEN};
pub use paper::{ControllerConfig, PaperController, RateObserver};
pub use pid::{Command, Gains, Pid, PidConfig, PidState};

use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};
use std::fmt;

/// The three controlled axes, in the order of every `[f64; 3]` here: x, y (earth frame), ψ.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    /// North position.
    X = 0,
    /// East position.
    Y = 1,
    /// Heading.
    Psi = 2,
}

/// Axis indices, for loops over `[f64; 3]`.
pub const AXES: [usize; 3] = [0, 1, 2];

/// Smallest signed angle: wraps `a` (rad) into `[−π, π)`.
#[inline]
pub fn ssa(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

/// Tracking error `e = η_ref − η` with the heading error wrapped by [`ssa`].
#[inline]
pub fn tracking_error(eta_ref: &[f64; 3], eta: &[f64; 3]) -> [f64; 3] {
    [
        eta_ref[0] - eta[0],
        eta_ref[1] - eta[1],
        ssa(eta_ref[2] - eta[2]),
    ]
}

/// Which control law runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Hash)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// Fixed-gain PID (paper eq. 15).
    Pid,
    /// PID with gains retuned by the Mamdani scheduler (paper eq. 14).
    FuzzyPid,
}

impl ControllerKind {
    /// The name used on the command line, in scenario files and in `log.csv`.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Pid => "pid",
            ControllerKind::FuzzyPid => "fuzzy-pid",
        }
    }

    /// Parses [`ControllerKind::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "pid" => Some(ControllerKind::Pid),
            "fuzzy-pid" => Some(ControllerKind::FuzzyPid),
            _ => None,
        }
    }
}

impl fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A controller name that is neither `pid` nor `fuzzy-pid`: what the command line refuses.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown controller `{0}` (expected pid or fuzzy-pid)")]
pub struct UnknownController(pub String);

/// Parses [`ControllerKind::name`], so that command-line parsers (clap) take the kind as a
/// typed argument and refuse anything else with [`UnknownController`].
impl std::str::FromStr for ControllerKind {
    type Err = UnknownController;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ControllerKind::from_name(s).ok_or_else(|| UnknownController(s.to_string()))
    }
}

#[cfg(test)]
mod from_str_tests {
    use super::ControllerKind;

    #[test]
    fn parses_each_name_and_refuses_others_in_words() {
        for kind in [ControllerKind::Pid, ControllerKind::FuzzyPid] {
            assert_eq!(kind.name().parse::<ControllerKind>(), Ok(kind));
        }
        for bad in ["lqr", "", "PID", " pid", "fuzzy_pid"] {
            let e = bad.parse::<ControllerKind>().expect_err(bad);
            assert_eq!(
                e.to_string(),
                format!("unknown controller `{bad}` (expected pid or fuzzy-pid)")
            );
        }
    }
}
