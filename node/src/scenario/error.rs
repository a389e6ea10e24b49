//! Why a scenario was refused: `file: key: reason`.

use std::fmt;
use std::path::PathBuf;

/// A scenario that was refused: which file, which key, and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct ScenarioError {
    /// The file as the user named it.
    pub file: PathBuf,
    /// Dotted key path (`vessel.added_mass.x_udot`), or `line L, column C` for syntax errors.
    pub key: String,
    /// What is wrong, in words.
    pub reason: String,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}: {}", self.file.display(), self.key, self.reason)
    }
}
