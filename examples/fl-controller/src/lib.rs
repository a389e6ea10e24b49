//! `asv-fl-controller`: a model-based tracking law for the paper's vessel written the way a
//! user of the loop writes one, against the public APIs of `asv-controller` and `asv-plant`
//! only.
//!
//! Feedback linearisation (computed torque, Fossen 2011 §12.2): the law cancels the plant
//! crate's own `M`, `C(ν)` and `D(ν)` and imposes linear PD (optionally PID) error dynamics in
//! the earth frame on the reference's analytic velocity and acceleration. Its gains come from
//! the scenario file's `[external.feedback-linearization]` table ([`settings`]).

pub mod law;
pub mod settings;

pub use law::{FeedbackLinearization, FlState, NAME};
pub use settings::{InvalidSetting, Settings, Table, TABLE};
