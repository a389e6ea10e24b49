//! Which of the paper's laws runs, by the name the command line, scenario files and
//! `log.csv` use.

use serde::{Deserialize, Serialize};
use std::fmt;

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
mod tests {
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
