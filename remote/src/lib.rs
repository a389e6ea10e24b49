//! `asv-remote`: the Zenoh bridge that carries one run's samples between two hosts.
//!
//! The vessel side ([`vessel`]) sits beside the plant: it puts the run's states,
//! references and control samples on zenoh and publishes the shore's commands and ready
//! samples into the loop once [`guard`] found nothing wrong with them. The shore side
//! ([`shore`]) mirrors the vessel's samples into a run of its own host, where the
//! controllers run, and carries their commands back. The loop's own processes never link
//! zenoh: only this crate does. See `docs/remote.md`.

pub mod config;
pub mod counts;
pub mod credentials;
pub mod files;
pub mod guard;
pub mod keys;
pub mod link;
pub mod pingpong;
pub mod shore;
pub mod swaps;
pub mod vessel;
pub mod wire;

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How long a side keeps forwarding after the plant's final state, so that the last
/// commands, ready samples and the stop reach their peers.
pub const FINAL_LINGER: Duration = Duration::from_secs(2);

/// How long a forwarding thread blocks before it looks at the stop conditions again.
pub const POLL: Duration = Duration::from_millis(20);

/// Why a bridge stopped other than by a signal or the end of the run.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// iceoryx2, through asv-ipc.
    #[error(transparent)]
    Ipc(#[from] asv_ipc::IpcError),
    /// A zenoh call failed.
    #[error("zenoh: {what}: {reason}")]
    Zenoh { what: String, reason: String },
    /// The shore could not open a session with the vessel.
    #[error(
        "cannot reach {endpoint} or was refused by it (wrong or missing --credentials?): {reason}"
    )]
    Unreachable { endpoint: String, reason: String },
    /// The vessel answered a query with nothing usable.
    #[error("{what}: {reason}")]
    Query { what: String, reason: String },
    /// A file the bridge writes.
    #[error("{path}: {reason}")]
    File { path: String, reason: String },
    /// A forwarding thread panicked (a bug).
    #[error("the {0} thread panicked")]
    Panic(&'static str),
}

/// Whether a forwarding loop goes on: no stop asked by the other thread, no signal, and
/// not yet [`FINAL_LINGER`] past the final state (`final_at`).
pub(crate) fn keep_going(stop: &AtomicBool, final_at: Option<Instant>) -> bool {
    !stop.load(Ordering::Relaxed)
        && !asv_ipc::termination_requested()
        && final_at.is_none_or(|t| t.elapsed() < FINAL_LINGER)
}

/// One line on stdout, flushed: `ready`, `final` (the callers wait on them).
pub fn say(line: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{line}");
    let _ = out.flush();
}

/// Tells the other thread to stop once this one has, whatever its result.
pub(crate) fn stopping<T>(stop: &AtomicBool, r: T) -> T {
    stop.store(true, Ordering::Relaxed);
    r
}

impl BridgeError {
    pub(crate) fn zenoh(what: String, e: impl std::fmt::Display) -> Self {
        BridgeError::Zenoh {
            what,
            reason: e.to_string(),
        }
    }
}
