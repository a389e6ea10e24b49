//! The controllers ashore a run has granted epochs to (`asv join`), and the bounds on them.

use std::time::Duration;

/// Remote controllers a run grants epochs to over its life (each join is one): a bound on
/// what an authenticated peer can make the supervisor keep.
pub const MAX_JOINS: usize = 256;

/// How long tick 0 waits for the first remote controller (`asv run --wait-for-join`): less
/// than the loop processes wait for START (30 s).
pub const JOIN_WAIT: Duration = Duration::from_secs(25);

/// A remote controller that joined: its name and the epoch it was granted.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) struct Joined {
    /// `None`: epoch 1 reserved for the first join (`--wait-for-join`), not yet taken.
    pub(super) name: Option<String>,
    pub(super) epoch: u32,
}
