//! The paper's trajectory-tracking controllers (SPEC §2): a PID and a Mamdani Fuzzy-PID that
//! retunes the same PID's gains every tick.
//!
//! Pure: no I/O, no clock. The in-process simulation and the `asv-controller` process call the
//! same [`Controller::step`]. Each law hands its state over as a [`Handover`] block of its own
//! layout ([`Freezable`]; the PID's is its [`PidState`]) so that a new instance can take it over
//! (hot-swap, restart) and continue without a bump.

pub mod axes;
pub mod fuzzy;
pub mod handover;
pub mod kind;
pub mod law;
pub mod paper;
pub mod pid;

pub use axes::{ssa, tracking_error, Axis, AXES};
pub use fuzzy::{FuzzyConfig, RuleBases, RuleTable, Term};
pub use handover::{
    layout_id, Freezable, HandoverError, HandoverReader, HandoverWriter, HANDOVER_CAPACITY,
};
pub use kind::{ControllerKind, UnknownController};
pub use law::{is_valid_name, ControlInput, Controller, Handover, Predecessor, MAX_NAME_LEN};
pub use paper::{ControllerConfig, PaperController, RateObserver};
pub use pid::{Command, Gains, Pid, PidConfig, PidState};
