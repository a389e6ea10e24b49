//! What the recorder holds of one tick until it is written: its samples, and up to
//! [`COMMANDS_PER_TICK`] commands.

use asv_ipc::samples::{AppliedSample, ReferenceSample, StateSample};

/// What the recorder keeps of a command: who produced it and with which gains.
#[derive(Debug, Clone, Copy)]
pub(super) struct CommandSlot {
    pub(super) epoch: u32,
    pub(super) name: asv_ipc::samples::ControllerName,
    pub(super) gains: [f64; 9],
    pub(super) t_receive_ns: u64,
    pub(super) t_publish_ns: u64,
}

/// Commands one tick keeps: the active controller's, the one a swap or a failover hands the
/// loop to, and two more (a second controller ashore, a restarted one). Any further standby's
/// shadow command replaces an unprotected one: it is counted, but never applied.
pub(super) const COMMANDS_PER_TICK: usize = 4;

/// What has been received of one tick.
#[derive(Debug, Clone, Copy)]
pub(super) struct Slot {
    /// The tick this slot holds (slots are reused every [`WINDOW`] ticks).
    pub(super) k: u64,
    pub(super) state: Option<StateSample>,
    pub(super) reference: Option<ReferenceSample>,
    pub(super) applied: Option<AppliedSample>,
    pub(super) commands: [Option<CommandSlot>; COMMANDS_PER_TICK],
}

impl Slot {
    pub(super) fn empty(k: u64) -> Self {
        Self {
            k,
            state: None,
            reference: None,
            applied: None,
            commands: [None; COMMANDS_PER_TICK],
        }
    }
}
