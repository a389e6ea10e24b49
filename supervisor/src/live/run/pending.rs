//! A swap under way: the standby shadowing until its tick.

use asv_ipc::monotonic_ns;

/// A controller started but not yet active.
#[derive(Debug, Clone)]
pub(super) struct Pending {
    pub(super) epoch: u32,
    /// When it was started (for the time-out).
    pub(super) started_ns: u64,
    /// ACTIVATE_EPOCH has been sent.
    pub(super) activated: bool,
    /// The `asv swap` request to answer, if any.
    pub(super) request: Option<u64>,
}

impl Pending {
    /// Controller `epoch`, started now, for `request` (none for a restart).
    pub(super) fn new(epoch: u32, request: Option<u64>) -> Self {
        Self {
            epoch,
            started_ns: monotonic_ns(),
            activated: false,
            request,
        }
    }
}
