//! The runtime of the ASV loop's processes (plant, controller, reference): what they share,
//! so that each process binary is a few lines in its domain crate and a user's controller is
//! one call, [`run_controller`].
//!
//! - [`scenario`]: the scenario file, read by every process and the supervisor alike;
//! - [`args`]: the command line the supervisor gives every process, and exit codes;
//! - [`handshake`]: ready, start, heartbeat and stop with the supervisor;
//! - [`tick`]: the clock, the tick schedule and the plant's command gate (pure logic);
//! - [`wire`]: domain types to and from `asv-ipc`'s samples;
//! - [`controller`]: standby, shadowing, take-over and resume of a controller instance, over
//!   [`controller::ControllerPorts`] (iceoryx2 in the process, a fake in tests);
//! - [`plant`] and [`mod@reference`]: the other two loops, likewise over
//!   [`plant::PlantPorts`] and [`reference::ReferencePorts`].
//!
//! Every loop takes its time from an injected [`tick::Clock`], so the unit tests drive them
//! with [`tick::ManualClock`] without sleeping.
//!
//! No iceoryx2 type appears here: `asv-ipc` owns every iceoryx2 detail.

pub mod args;
pub mod controller;
pub mod gate;
pub mod handshake;
pub mod plant;
pub mod process;
pub mod reference;
pub mod replay;
pub mod scenario;
pub mod spin;
pub mod testing;
pub mod tick;
pub mod wire;

pub use args::{exit_code, BadInput, NodeArgs};
pub use controller::{run_controller, run_controller_with};
pub use handshake::Handshake;
pub use process::{apply_rt_priority, clean_up_if_orphaned, die_with_parent, init_process_tracing};

/// How many ticks the reference generator publishes ahead of the plant (references are pure
/// functions of time, so running ahead costs nothing and spares a wake-up per tick).
pub const REFERENCE_LOOKAHEAD: u64 = 512;

/// A controller switch is named at least this many ticks after the last tick the supervisor
/// has seen applied, so that the plant (which looks at run control every 8 ticks) and the
/// new controller know it before it comes.
pub const SWITCH_LEAD_TICKS: u64 = scenario::SWAP_LEAD_TICKS;
