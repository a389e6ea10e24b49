//! The controller epochs of a run: how each came to be and how it was started.

use std::path::PathBuf;

use asv_controller::ControllerKind;

/// How a controller epoch came to be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Origin {
    /// Epoch 1.
    Initial,
    /// A scheduled or requested swap.
    Swap,
    /// A restart after the previous instance failed.
    Restart,
    /// A controller on another host (`asv join`): no child of this supervisor.
    Remote,
    /// The local fallback that shadows a remote controller in command.
    Fallback,
}

/// One controller epoch of the run.
#[derive(Debug, Clone)]
pub(super) struct Epoch {
    pub(super) epoch: u32,
    /// The built-in law it runs (`--kind`); `None` for an external binary's own law.
    pub(super) kind: Option<ControllerKind>,
    pub(super) origin: Origin,
    /// A scheduled swap's standby: the tick it takes over at (`--activate-at`).
    pub(super) activate_at: Option<u64>,
    /// Settings a restart keeps: another binary (`asv swap --bin`) and another scenario file
    /// for its settings (`asv swap --scenario`).
    pub(super) launch: Launch,
}

/// How a controller instance was started, so that its replacement is started the same way.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct Launch {
    pub(super) bin: Option<PathBuf>,
    pub(super) scenario: Option<String>,
}
