//! Service names and their QoS, in one place, so that every process opens every service with
//! identical settings (iceoryx2 refuses to open a service whose settings are smaller than the
//! ones requested).
//!
//! ## Overflow policy
//!
//! All services use iceoryx2's *safe overflow*: a publisher never blocks; when a subscriber's
//! buffer is full, its oldest sample is replaced by the newest. A real-time plant must never
//! be stalled by a slow consumer (the recorder, a dying controller). The price is that a
//! consumer can lose samples, and it sees that as a gap in `k`: the supervisor's recorder
//! counts `lost_samples` from those gaps, and subscribes with a buffer of
//! [`RECORDER_BUFFER`] samples so that, draining in batches, it does not lose any in practice.

use iceoryx2::prelude::ZeroCopySend;

use crate::samples::{
    AppliedSample, CommandSample, ControlSample, ReadySample, RecorderProgress, ReferenceSample,
    StateSample, SwapReply, SwapRequest,
};

/// QoS of one publish-subscribe service and its paired event service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceSpec {
    /// Service name, e.g. `"asv/state"`; the paired event service is `"<name>/event"`.
    /// Names need no run prefix: the prefix is applied to every iceoryx2 file of the run.
    pub name: &'static str,
    /// Paired event service name (`"<name>/event"`).
    pub event_name: &'static str,
    /// Largest buffer a subscriber may ask for; sizes every publisher's sample pool
    /// (`max_subscribers * (buffer + 2) + history + 2` samples).
    pub subscriber_max_buffer_size: usize,
    /// Buffer of a subscriber created without an explicit size.
    pub default_buffer_size: usize,
    /// Samples a publisher keeps for subscribers that connect later and ask for history.
    pub history_size: usize,
    /// Publishers that may exist at once (e.g. old and new controller during a swap).
    pub max_publishers: usize,
    /// Subscribers that may exist at once.
    pub max_subscribers: usize,
    /// Processes (nodes) that may have the service open at once; dead nodes hold a slot
    /// until they are cleaned up.
    pub max_nodes: usize,
}

/// Buffer size for a consumer that must not lose a tick while it drains in batches
/// (the supervisor's recorder): 40 s of 10 ms ticks.
pub const RECORDER_BUFFER: usize = 4096;

/// Lockstep: ticks the plant may run ahead of what the recorder has drained (it looks every
/// few ticks, so a few more). A quarter of the buffer: the reference runs up to
/// [`REFERENCE_HISTORY`]/2 ticks ahead of the plant and a swap doubles the commands of a
/// tick, and neither may fill a recorder buffer before the next drain.
pub const RECORDER_LEAD: u64 = (RECORDER_BUFFER / 4) as u64;

const DATA_NODES: usize = 64;

/// Subscribers the run itself may have on a loop data service at once: four controller
/// instances (the active one, a standby during a swap, a restarted one and a dead one not yet
/// cleaned up), the plant or the reference, and the supervisor's recorder.
pub const RUN_SUBSCRIBERS: usize = 6;

/// Monitoring tools ("taps": outside iceoryx2 clients, see docs/protocol.md, "Attaching a
/// monitoring tool") that can subscribe to each loop data service beside the run, whatever
/// the run is doing (a swap, a restart).
pub const TAP_SUBSCRIBERS: usize = 4;

/// Subscribers a loop data service (state, reference, command, applied) may have at once:
/// [`RUN_SUBSCRIBERS`], two spare (ports of a dead process or tap not cleaned up yet) and
/// [`TAP_SUBSCRIBERS`]. Every publisher's sample pool is sized `max_subscribers *
/// (RECORDER_BUFFER + 2)` samples: 16 made a run create 55 MB of shared memory, 8 (no taps)
/// 28 MB, 12 makes it 42 MB.
pub const DATA_SUBSCRIBERS: usize = RUN_SUBSCRIBERS + 2 + TAP_SUBSCRIBERS;

/// References kept for late subscribers: the reference generator runs up to 512 ticks
/// ahead, so a controller that starts mid-run (swap, restart) asks for this much history to
/// get the references of the ticks still to come.
pub const REFERENCE_HISTORY: usize = 1024;

/// `StateSample`, plant -> all.
pub const STATE: ServiceSpec = ServiceSpec {
    name: "asv/state",
    event_name: "asv/state/event",
    subscriber_max_buffer_size: RECORDER_BUFFER,
    default_buffer_size: 64,
    history_size: 1,
    max_publishers: 2,
    max_subscribers: DATA_SUBSCRIBERS,
    max_nodes: DATA_NODES,
};

/// `ReferenceSample`, reference -> controller, supervisor. The reference may run ahead of
/// the plant, but by less than the consumers' buffer (default 64 ticks) or they lose the
/// oldest references.
pub const REFERENCE: ServiceSpec = ServiceSpec {
    name: "asv/reference",
    event_name: "asv/reference/event",
    subscriber_max_buffer_size: RECORDER_BUFFER,
    default_buffer_size: 64,
    history_size: REFERENCE_HISTORY,
    max_publishers: 2,
    max_subscribers: DATA_SUBSCRIBERS,
    max_nodes: DATA_NODES,
};

/// `CommandSample`, controller(s) -> plant, supervisor. Four publishers: the active and a
/// standby controller during a swap, plus a restarted one while a dead one is not yet
/// cleaned up.
pub const COMMAND: ServiceSpec = ServiceSpec {
    name: "asv/command",
    event_name: "asv/command/event",
    subscriber_max_buffer_size: RECORDER_BUFFER,
    default_buffer_size: 64,
    history_size: 1,
    max_publishers: 8,
    max_subscribers: DATA_SUBSCRIBERS,
    max_nodes: DATA_NODES,
};

/// `AppliedSample`, plant -> supervisor.
pub const APPLIED: ServiceSpec = ServiceSpec {
    name: "asv/applied",
    event_name: "asv/applied/event",
    subscriber_max_buffer_size: RECORDER_BUFFER,
    default_buffer_size: 64,
    history_size: 1,
    max_publishers: 2,
    max_subscribers: DATA_SUBSCRIBERS,
    max_nodes: DATA_NODES,
};

/// `ControlSample`, supervisor -> all processes. Keeps a history of 16 so that a process
/// that subscribes late can ask for what it missed.
pub const CONTROL: ServiceSpec = ServiceSpec {
    name: "asv/control",
    event_name: "asv/control/event",
    subscriber_max_buffer_size: 256,
    default_buffer_size: 64,
    history_size: 16,
    max_publishers: 2,
    max_subscribers: 16,
    max_nodes: DATA_NODES,
};

/// `ReadySample`, every process -> supervisor (ready, then heartbeats). Many publishers:
/// plant, reference, controllers of several epochs, restarts.
pub const READY: ServiceSpec = ServiceSpec {
    name: "asv/ready",
    event_name: "asv/ready/event",
    subscriber_max_buffer_size: 256,
    default_buffer_size: 256,
    history_size: 0,
    max_publishers: 32,
    max_subscribers: 4,
    max_nodes: DATA_NODES,
};

/// `SwapRequest`, `asv swap` -> supervisor.
pub const SWAP_REQUEST: ServiceSpec = ServiceSpec {
    name: "asv/swap-request",
    event_name: "asv/swap-request/event",
    subscriber_max_buffer_size: 16,
    default_buffer_size: 16,
    history_size: 0,
    max_publishers: 8,
    max_subscribers: 2,
    max_nodes: DATA_NODES,
};

/// `SwapReply`, supervisor -> `asv swap`.
pub const SWAP_REPLY: ServiceSpec = ServiceSpec {
    name: "asv/swap-reply",
    event_name: "asv/swap-reply/event",
    subscriber_max_buffer_size: 16,
    default_buffer_size: 16,
    history_size: 0,
    max_publishers: 2,
    max_subscribers: 16,
    max_nodes: DATA_NODES,
};

/// `RecorderProgress`, supervisor -> plant (lockstep back-pressure). Safe overflow keeps the
/// newest, which is all the plant needs.
pub const RECORDER: ServiceSpec = ServiceSpec {
    name: "asv/recorder",
    event_name: "asv/recorder/event",
    subscriber_max_buffer_size: 4,
    default_buffer_size: 4,
    history_size: 1,
    max_publishers: 2,
    max_subscribers: 4,
    max_nodes: DATA_NODES,
};

/// Every service of a run, e.g. for diagnostics.
pub const ALL: [ServiceSpec; 9] = [
    STATE,
    REFERENCE,
    COMMAND,
    APPLIED,
    CONTROL,
    READY,
    SWAP_REQUEST,
    SWAP_REPLY,
    RECORDER,
];

/// A payload that can travel through a service: `#[repr(C)]`, `Copy`, `ZeroCopySend`.
/// Blanket-implemented; it exists so signatures need not spell out the bounds.
pub trait Payload: core::fmt::Debug + Copy + ZeroCopySend + 'static {}

impl<T: core::fmt::Debug + Copy + ZeroCopySend + 'static> Payload for T {}

/// Binds a sample type to its service, so `session.sender::<StateSample>()` cannot open the
/// wrong service.
pub trait Topic: Payload {
    /// The service this sample type travels on.
    const SPEC: ServiceSpec;
}

impl Topic for StateSample {
    const SPEC: ServiceSpec = STATE;
}
impl Topic for ReferenceSample {
    const SPEC: ServiceSpec = REFERENCE;
}
impl Topic for CommandSample {
    const SPEC: ServiceSpec = COMMAND;
}
impl Topic for AppliedSample {
    const SPEC: ServiceSpec = APPLIED;
}
impl Topic for ControlSample {
    const SPEC: ServiceSpec = CONTROL;
}
impl Topic for SwapRequest {
    const SPEC: ServiceSpec = SWAP_REQUEST;
}
impl Topic for SwapReply {
    const SPEC: ServiceSpec = SWAP_REPLY;
}
impl Topic for ReadySample {
    const SPEC: ServiceSpec = READY;
}
impl Topic for RecorderProgress {
    const SPEC: ServiceSpec = RECORDER;
}
