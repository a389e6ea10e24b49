//! Why a replay stopped: one type for the in-process replay and the external binary's.

/// Why a replay stopped.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The folder's scenario does not give the recorded run (bad input).
    #[error("{0}")]
    Mismatch(String),
    /// The recorded run names a controller this replay cannot rebuild (bad input).
    #[error("{0}")]
    Unsupported(String),
    /// A line of the log is not what a run writes (bad input).
    #[error("{0}")]
    BadLog(String),
    /// Reading the log, talking to the binary or writing the output failed.
    #[error("{0}")]
    Io(String),
}
