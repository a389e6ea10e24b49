//! The payloads exchanged between the ASV processes.
//!
//! Every type is `#[repr(C)]`, `Copy`, holds only `u64`/`u32`/`f64` (arrays of them) and has
//! a stable iceoryx2 type name, so that processes built from different crates agree on the
//! layout. Changing any field (order, type, count) is a wire change: bump
//! [`PAYLOAD_VERSION`](crate::PAYLOAD_VERSION), which every service carries as an attribute,
//! so that a stale binary fails to open the service instead of misreading memory. The unit
//! tests at the bottom pin sizes and alignments so such a change is visible in review.

use iceoryx2::prelude::ZeroCopySend;

/// Version of the sample layouts in this module. Every service is created with it as an
/// attribute and opened only by peers with the same value, so a binary built against other
/// layouts fails at `Session::sender`/`receiver` instead of misreading shared memory.
/// Bump it with every layout change.
pub const PAYLOAD_VERSION: u32 = 7;

/// Plant -> everyone: the vessel state at the start of tick `k` (before `cmd_k` acts).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("asv::StateSample")]
pub struct StateSample {
    /// Tick number, `t_k = k * dt`.
    pub k: u64,
    /// Pose `[x, y, psi]` in the earth frame (m, m, rad; `psi` unwrapped).
    pub eta: [f64; 3],
    /// Body velocities `[u, v, r]` (m/s, m/s, rad/s).
    pub nu: [f64; 3],
    /// CLOCK_MONOTONIC ns at which the plant woke up for this tick.
    pub t_wake_ns: u64,
    /// CLOCK_MONOTONIC ns just before this sample was published.
    pub t_publish_ns: u64,
    /// Bit set, see [`StateSample::FLAG_FINAL`].
    pub flags: u32,
    /// The controller epoch whose `cmd_k` the plant accepts for this tick: a controller of
    /// another epoch learns from it that it has been superseded (and exits), a standby one
    /// that it is now active (and takes over).
    pub active_epoch: u32,
}

impl StateSample {
    /// `flags` bit 0: this is the last tick of the run; peers finish and exit after it.
    pub const FLAG_FINAL: u32 = 1;
    /// `flags` bit 1: the plant skipped this tick (it was behind its schedule); the state is
    /// published for the record only and controllers do not answer it.
    pub const FLAG_SKIPPED: u32 = 2;

    /// Whether [`Self::FLAG_FINAL`] is set, so consumers need not repeat the bit test.
    pub fn is_final(&self) -> bool {
        self.flags & Self::FLAG_FINAL != 0
    }

    /// Whether [`Self::FLAG_SKIPPED`] is set.
    pub fn is_skipped(&self) -> bool {
        self.flags & Self::FLAG_SKIPPED != 0
    }
}

/// Reference generator -> controller/supervisor: `eta_ref(t_k)` and its analytic derivatives.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("asv::ReferenceSample")]
pub struct ReferenceSample {
    /// Tick number the reference is evaluated at.
    pub k: u64,
    /// `[x_r, y_r, psi_r]` (m, m, rad; `psi_r` unwrapped).
    pub eta_ref: [f64; 3],
    /// First time derivative of `eta_ref`.
    pub eta_ref_dot: [f64; 3],
    /// Second time derivative of `eta_ref`.
    pub eta_ref_ddot: [f64; 3],
    /// CLOCK_MONOTONIC ns just before publishing.
    pub t_publish_ns: u64,
}

/// The controller's hand-over state, sent with every command so that a standby or restarted
/// instance of the same law can take over bumplessly: a byte block whose layout the law
/// defines (`asv_controller::Freezable`), tagged with its layout id and version.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("asv::HandoverState")]
pub struct HandoverState {
    /// The law's layout id (0: no state).
    pub layout: u32,
    /// The layout's version.
    pub version: u32,
    /// Bytes of `bytes` in use, at most [`HandoverState::CAPACITY`]; a receiver treats a
    /// larger value as a malformed command.
    pub len: u32,
    /// Explicit padding so the struct has no uninitialised bytes; always 0.
    pub _pad: u32,
    /// The state, then zeros.
    pub bytes: [u8; HandoverState::CAPACITY],
}

impl HandoverState {
    /// Bytes a block holds at most (`asv_controller::HANDOVER_CAPACITY`).
    pub const CAPACITY: usize = 240;
}

impl Default for HandoverState {
    fn default() -> Self {
        Self {
            layout: 0,
            version: 0,
            len: 0,
            _pad: 0,
            bytes: [0; Self::CAPACITY],
        }
    }
}

/// The name of a control law (`pid`, `fuzzy-pid`, or a user's, e.g. `feedback-linearization`)
/// as it travels in every command: ASCII, NUL-padded, so the sample stays fixed-size.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("asv::ControllerName")]
pub struct ControllerName {
    /// The name's bytes, then NULs.
    pub bytes: [u8; ControllerName::CAPACITY],
}

impl ControllerName {
    /// Longest name, bytes.
    pub const CAPACITY: usize = 32;

    /// `name` on the wire; `None` when it is longer than [`ControllerName::CAPACITY`] bytes,
    /// empty, or holds a NUL.
    pub fn new(name: &str) -> Option<Self> {
        let b = name.as_bytes();
        if b.is_empty() || b.len() > Self::CAPACITY || b.contains(&0) {
            return None;
        }
        let mut bytes = [0; Self::CAPACITY];
        bytes[..b.len()].copy_from_slice(b);
        Some(Self { bytes })
    }

    /// The name back; `None` when the bytes are not a name [`ControllerName::new`] makes
    /// (not UTF-8, or empty): a receiver treats such a command as malformed.
    pub fn as_str(&self) -> Option<&str> {
        let len = self
            .bytes
            .iter()
            .position(|b| *b == 0)
            .unwrap_or(Self::CAPACITY);
        if len == 0 || self.bytes[len..].iter().any(|b| *b != 0) {
            return None;
        }
        std::str::from_utf8(&self.bytes[..len]).ok()
    }
}

/// Controller -> plant/supervisor: the command for tick `k`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("asv::CommandSample")]
pub struct CommandSample {
    /// Tick of the state/reference pair this command was computed from.
    pub k: u64,
    /// Epoch of the controller instance; the plant accepts only the active epoch.
    pub epoch: u32,
    /// Explicit padding so the struct has no uninitialised bytes; always 0.
    pub _pad: u32,
    /// The law that computed it, as named in `log.csv`'s `controller` column.
    pub name: ControllerName,
    /// Generalised force `[tau_x, tau_y, tau_psi]` in the body frame (N, N, N m).
    pub tau: [f64; 3],
    /// Gains used for this command:
    /// `[kp_x, ki_x, kd_x, kp_y, ki_y, kd_y, kp_psi, ki_psi, kd_psi]`.
    pub gains: [f64; 9],
    /// Controller state after computing this command, for bumpless hand-over.
    pub handover: HandoverState,
    /// CLOCK_MONOTONIC ns when the controller held both `state_k` and `ref_k`.
    pub t_receive_ns: u64,
    /// CLOCK_MONOTONIC ns just before publishing.
    pub t_publish_ns: u64,
}

/// Plant -> supervisor: what the plant actually applied over tick `k`, for recording and timing.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("asv::AppliedSample")]
pub struct AppliedSample {
    /// Tick the command was applied over, `[t_k, t_{k+1})`.
    pub k: u64,
    /// Epoch of the command applied (the last accepted one when a failsafe holds it).
    pub epoch: u32,
    /// One of `STATUS_*`.
    pub status: u32,
    /// The force actually applied.
    pub tau: [f64; 3],
    /// CLOCK_MONOTONIC ns when the plant woke for tick `k`.
    pub t_wake_ns: u64,
    /// CLOCK_MONOTONIC ns when `state_k` was published.
    pub t_state_publish_ns: u64,
    /// CLOCK_MONOTONIC ns when the plant held `cmd_k` (0 when a failsafe was applied).
    pub t_command_ns: u64,
    /// Tick of the accepted command whose force is applied or held ([`Self::NO_SOURCE`]
    /// before the first accepted command). A restarted controller reads it with `handover`.
    pub source_k: u64,
    /// The hand-over state that accepted command carried: what a controller restarted after
    /// a failure rebuilds its derivative filter from.
    pub handover: HandoverState,
}

impl AppliedSample {
    /// `source_k`: no command has been accepted yet.
    pub const NO_SOURCE: u64 = u64::MAX;
    /// `status`: the plant fell behind its schedule (stopped, or starved of CPU) and skipped
    /// this tick: it integrated it under the failsafe without waiting for a command.
    pub const STATUS_SKIPPED: u32 = 3;
    /// `status`: the controller's `cmd_k` was applied.
    pub const STATUS_APPLIED: u32 = 0;
    /// `status`: failsafe, `cmd_k` missed its deadline.
    pub const STATUS_FAILSAFE_DEADLINE_MISS: u32 = 1;
    /// `status`: failsafe, `cmd_k` was rejected (non-finite or out of range).
    pub const STATUS_FAILSAFE_REJECTED: u32 = 2;
}

/// Supervisor -> plant, lockstep only: how far the recorder has drained. The plant stays
/// within [`RECORDER_LEAD`](crate::spec::RECORDER_LEAD) ticks of it, so a recorder starved of
/// CPU slows the loop down instead of losing samples to its full buffers.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("asv::RecorderProgress")]
pub struct RecorderProgress {
    /// Every tick below this has had its applied command received and drained.
    pub applied_done: u64,
}

/// Supervisor -> processes: run control. Build it with the constructors, which document
/// which field carries what.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("asv::ControlSample")]
pub struct ControlSample {
    /// One of [`ControlSample::START`], [`ControlSample::STOP`],
    /// [`ControlSample::ACTIVATE_EPOCH`].
    pub kind: u32,
    /// ACTIVATE_EPOCH: the epoch that becomes active; otherwise 0.
    pub epoch: u32,
    /// START: absolute CLOCK_MONOTONIC ns of tick 0. ACTIVATE_EPOCH: first tick of the new
    /// epoch (same as `tick`). STOP: 0.
    pub arg: u64,
    /// START: first tick (0). STOP: last tick to run (`u64::MAX`: stop now).
    /// ACTIVATE_EPOCH: first tick of the new epoch.
    pub tick: u64,
}

impl ControlSample {
    /// `kind`: start ticking; `arg` = t0 (CLOCK_MONOTONIC ns of tick 0).
    pub const START: u32 = 1;
    /// `kind`: stop after tick `tick`, then exit.
    pub const STOP: u32 = 2;
    /// `kind`: from tick `arg`/`tick` on, commands of epoch `epoch` are the active ones.
    pub const ACTIVATE_EPOCH: u32 = 3;

    /// START with tick 0 at absolute CLOCK_MONOTONIC `t0_ns`.
    pub fn start(t0_ns: u64) -> Self {
        Self {
            kind: Self::START,
            epoch: 0,
            arg: t0_ns,
            tick: 0,
        }
    }

    /// STOP after `last_tick` (`u64::MAX`: as soon as possible).
    pub fn stop(last_tick: u64) -> Self {
        Self {
            kind: Self::STOP,
            epoch: 0,
            arg: 0,
            tick: last_tick,
        }
    }

    /// ACTIVATE_EPOCH `epoch` from tick `from_tick` on (the swap tick).
    pub fn activate_epoch(epoch: u32, from_tick: u64) -> Self {
        Self {
            kind: Self::ACTIVATE_EPOCH,
            epoch,
            arg: from_tick,
            tick: from_tick,
        }
    }
}

/// Length of the fixed text fields of [`SwapRequest`].
pub const SWAP_TEXT_LEN: usize = 256;

/// `asv swap` -> supervisor: replace the active controller.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("asv::SwapRequest")]
pub struct SwapRequest {
    /// Request id chosen by the requester, echoed in the reply.
    pub id: u64,
    /// Controller kind, as in [`CommandSample::kind`].
    pub kind: u32,
    /// Bytes used in `bin`.
    pub bin_len: u32,
    /// Bytes used in `scenario`.
    pub scenario_len: u32,
    /// What is asked: [`SwapRequest::START`] (0, what every older client sends),
    /// [`SwapRequest::JOIN`] or [`SwapRequest::REMOTE`].
    pub mode: u32,
    /// [`SwapRequest::START`]: the controller binary to start (UTF-8 path; empty: the
    /// usual `asv-controller`). [`SwapRequest::JOIN`] and [`SwapRequest::REMOTE`]: the
    /// remote controller's name.
    pub bin: [u8; SWAP_TEXT_LEN],
    /// Scenario file for the new controller's settings (UTF-8 path; empty: the run's).
    pub scenario: [u8; SWAP_TEXT_LEN],
}

impl SwapRequest {
    /// Start a controller on this host and hand it the loop (`asv swap KIND`).
    pub const START: u32 = 0;
    /// Reserve an epoch for a controller on another host, which then shadows the loop as
    /// a standby (`asv join`); the reply's `epoch` is its epoch, its `tick` 1 in lockstep.
    pub const JOIN: u32 = 1;
    /// Hand the loop to the joined remote controller named in `bin` (`asv swap --remote`).
    pub const REMOTE: u32 = 2;
}

impl Default for SwapRequest {
    fn default() -> Self {
        Self {
            id: 0,
            kind: 0,
            bin_len: 0,
            scenario_len: 0,
            mode: Self::START,
            bin: [0; SWAP_TEXT_LEN],
            scenario: [0; SWAP_TEXT_LEN],
        }
    }
}

/// Supervisor -> `asv swap`: what became of a [`SwapRequest`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("asv::SwapReply")]
pub struct SwapReply {
    /// The request's id.
    pub id: u64,
    /// 0: swapped; 1: refused (see `message`).
    pub status: u32,
    /// New controller epoch (when swapped).
    pub epoch: u32,
    /// First tick of the new controller (when swapped).
    pub tick: u64,
    /// Bytes used in `message`.
    pub message_len: u32,
    /// Explicit padding; always 0.
    pub _pad: u32,
    /// Human-readable outcome (UTF-8).
    pub message: [u8; 120],
}

impl Default for SwapReply {
    fn default() -> Self {
        Self {
            id: 0,
            status: 0,
            epoch: 0,
            tick: 0,
            message_len: 0,
            _pad: 0,
            message: [0; 120],
        }
    }
}

/// Processes -> supervisor: "I am subscribed and ready" and, repeated, a heartbeat.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("asv::ReadySample")]
pub struct ReadySample {
    /// Who: [`ReadySample::PLANT`], [`ReadySample::CONTROLLER`], [`ReadySample::REFERENCE`]
    /// or [`ReadySample::BRIDGE`].
    pub process: u32,
    /// Controller epoch (0 for plant and reference).
    pub epoch: u32,
    /// OS process id, so the supervisor can match it to the child it spawned.
    pub pid: u32,
    /// A controller's law, as it names itself in its commands (empty for plant and
    /// reference): the supervisor knows an external controller's name before its first
    /// command.
    pub name: ControllerName,
    /// Explicit padding so the struct has no uninitialised bytes; always 0.
    pub _pad: u32,
    /// CLOCK_MONOTONIC ns when the process began joining the run (creating its iceoryx2
    /// node): what came before is its start-up (exec, arguments, scenario file).
    pub t_join_ns: u64,
    /// CLOCK_MONOTONIC ns when its iceoryx2 node existed.
    pub t_node_ns: u64,
    /// CLOCK_MONOTONIC ns when all its ports were open (services opened or created and
    /// connected): from here it only says "ready" and waits for START.
    pub t_ports_ns: u64,
}

impl ReadySample {
    /// `process`: the plant.
    pub const PLANT: u32 = 0;
    /// `process`: a controller instance (see `epoch`).
    pub const CONTROLLER: u32 = 1;
    /// `process`: the reference generator.
    pub const REFERENCE: u32 = 2;
    /// `process`: the Zenoh bridge of `asv run --remote` (`asv-bridge vessel`), once it
    /// listens and its ports are open.
    pub const BRIDGE: u32 = 3;
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{align_of, offset_of, size_of};

    #[test]
    fn controller_names_round_trip_and_malformed_ones_are_refused() {
        for name in [
            "pid",
            "fuzzy-pid",
            "feedback-linearization",
            &"a".repeat(32),
        ] {
            assert_eq!(
                ControllerName::new(name)
                    .and_then(|n| n.as_str().map(String::from))
                    .as_deref(),
                Some(name)
            );
        }
        assert_eq!(ControllerName::new(""), None);
        assert_eq!(ControllerName::new(&"a".repeat(33)), None);
        assert_eq!(ControllerName::new("a\0b"), None);
        assert_eq!(ControllerName::default().as_str(), None);
        let mut gap = ControllerName::new("pid").expect("valid");
        gap.bytes[5] = b'x';
        assert_eq!(gap.as_str(), None, "bytes after the NUL");
        let mut bad = ControllerName::new("pid").expect("valid");
        bad.bytes[0] = 0xff;
        assert_eq!(bad.as_str(), None, "not UTF-8");
    }

    #[test]
    fn sizes_and_alignment_are_pinned() {
        assert_eq!(
            (size_of::<StateSample>(), align_of::<StateSample>()),
            (80, 8)
        );
        assert_eq!(offset_of!(StateSample, flags), 72);
        assert_eq!(offset_of!(StateSample, active_epoch), 76);
        assert_eq!(
            (size_of::<ReferenceSample>(), align_of::<ReferenceSample>()),
            (88, 8)
        );
        assert_eq!(
            (size_of::<HandoverState>(), align_of::<HandoverState>()),
            (256, 4)
        );
        assert_eq!(
            (size_of::<CommandSample>(), align_of::<CommandSample>()),
            (416, 8)
        );
        assert_eq!(offset_of!(CommandSample, name), 16);
        assert_eq!(offset_of!(CommandSample, tau), 48);
        assert_eq!(offset_of!(CommandSample, gains), 72);
        assert_eq!(offset_of!(CommandSample, handover), 144);
        assert_eq!(offset_of!(CommandSample, t_publish_ns), 408);
        assert_eq!(
            (size_of::<AppliedSample>(), align_of::<AppliedSample>()),
            (328, 8)
        );
        assert_eq!(
            (size_of::<ControlSample>(), align_of::<ControlSample>()),
            (24, 8)
        );
        assert_eq!(
            (
                size_of::<RecorderProgress>(),
                align_of::<RecorderProgress>()
            ),
            (8, 8)
        );
        assert_eq!(
            (size_of::<ReadySample>(), align_of::<ReadySample>()),
            (72, 8)
        );
        assert_eq!(offset_of!(ReadySample, t_join_ns), 48);
        assert_eq!(offset_of!(ReadySample, t_ports_ns), 64);
        assert_eq!(size_of::<SwapRequest>(), 24 + 2 * SWAP_TEXT_LEN);
        assert_eq!(size_of::<SwapReply>(), 152);
    }

    #[test]
    fn type_names_are_stable() {
        // SAFETY: `type_name` is only `unsafe` because implementors must guarantee a unique
        // layout per name; reading it has no preconditions.
        unsafe {
            assert_eq!(
                <StateSample as ZeroCopySend>::type_name(),
                "asv::StateSample"
            );
            assert_eq!(
                <ReferenceSample as ZeroCopySend>::type_name(),
                "asv::ReferenceSample"
            );
            assert_eq!(
                <CommandSample as ZeroCopySend>::type_name(),
                "asv::CommandSample"
            );
            assert_eq!(
                <AppliedSample as ZeroCopySend>::type_name(),
                "asv::AppliedSample"
            );
            assert_eq!(
                <ControlSample as ZeroCopySend>::type_name(),
                "asv::ControlSample"
            );
            assert_eq!(
                <ReadySample as ZeroCopySend>::type_name(),
                "asv::ReadySample"
            );
            assert_eq!(
                <RecorderProgress as ZeroCopySend>::type_name(),
                "asv::RecorderProgress"
            );
        }
    }

    #[test]
    fn control_constructors_fill_documented_fields() {
        let s = ControlSample::start(123);
        assert_eq!((s.kind, s.arg, s.tick), (ControlSample::START, 123, 0));
        let a = ControlSample::activate_epoch(2, 500);
        assert_eq!((a.kind, a.epoch, a.arg, a.tick), (3, 2, 500, 500));
        assert_eq!(ControlSample::stop(9).tick, 9);
        let f = StateSample {
            flags: StateSample::FLAG_FINAL,
            ..Default::default()
        };
        assert!(f.is_final());
    }
}
