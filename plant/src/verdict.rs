//! What the plant did with a tick: the one definition the plant's command gate decides
//! (`asv_node::gate`), the applied sample carries and `timing.csv` records.

/// Why the plant applied what it applied over a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// `cmd_k` of the active epoch, accepted.
    Applied,
    /// No acceptable `cmd_k` by the deadline: the failsafe was applied.
    DeadlineMiss,
    /// `cmd_k` was non-finite or outside `±τ_max`: refused, failsafe applied.
    Rejected,
    /// The plant was behind its schedule (stopped or starved) and skipped the tick: the
    /// failsafe was applied without waiting, so the loop resynchronises instead of replaying
    /// the missed ticks in a burst.
    Skipped,
}
