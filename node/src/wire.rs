//! Conversions between the domain types of the pure libraries and the wire samples of
//! `asv-ipc`, in one place so every process encodes and decodes identically.

use asv_controller::{Command, Handover};
use asv_ipc::samples::{AppliedSample, CommandSample, ControllerName, HandoverState};

use crate::gate::{IncomingCommand, Verdict};

// A law's block always fits the wire's.
const _: () = assert!(asv_controller::HANDOVER_CAPACITY == HandoverState::CAPACITY);

/// The law's hand-over block on the wire.
pub fn handover_to_wire(h: &Handover) -> HandoverState {
    let mut out = HandoverState {
        layout: h.layout(),
        version: h.version(),
        len: h.bytes().len() as u32,
        ..HandoverState::default()
    };
    out.bytes[..h.bytes().len()].copy_from_slice(h.bytes());
    out
}

/// The hand-over block back; `None` when it is not one [`handover_to_wire`] writes (a
/// length beyond the block, padding or bytes after its length that are not zero): a
/// malformed command, as the bridge judges it too.
pub fn handover_from_wire(h: &HandoverState) -> Option<Handover> {
    let len = usize::try_from(h.len).ok()?;
    let (bytes, rest) = (h.bytes.get(..len)?, h.bytes.get(len..)?);
    if h._pad != 0 || rest.iter().any(|b| *b != 0) {
        return None;
    }
    Handover::from_parts(h.layout, h.version, bytes)
}

/// `name` as the wire carries a law's name; `None` unless it is a controller name
/// ([`asv_controller::is_valid_name`]) — the one check every process and the log make.
pub fn law_name(name: &str) -> Option<ControllerName> {
    ControllerName::new(name).filter(|_| asv_controller::is_valid_name(name))
}

/// A command sample for tick `k` from controller `epoch`, whose law is `name` (a name
/// [`asv_controller::is_valid_name`] accepts, so it fits).
pub fn command_to_wire(
    k: u64,
    epoch: u32,
    name: ControllerName,
    cmd: &Command,
    state: &Handover,
    t_receive_ns: u64,
) -> CommandSample {
    CommandSample {
        k,
        epoch,
        _pad: 0,
        name,
        tau: cmd.tau,
        gains: cmd.gains.as_log_order(),
        handover: handover_to_wire(state),
        t_receive_ns,
        t_publish_ns: 0,
    }
}

/// The applied sample's `status` for each verdict of the plant, both ways.
const STATUSES: [(Verdict, u32); 4] = [
    (Verdict::Applied, AppliedSample::STATUS_APPLIED),
    (
        Verdict::DeadlineMiss,
        AppliedSample::STATUS_FAILSAFE_DEADLINE_MISS,
    ),
    (Verdict::Rejected, AppliedSample::STATUS_FAILSAFE_REJECTED),
    (Verdict::Skipped, AppliedSample::STATUS_SKIPPED),
];

/// The applied sample's `status` for the plant's verdict.
pub fn status_to_wire(verdict: Verdict) -> u32 {
    STATUSES
        .iter()
        .find(|(v, _)| *v == verdict)
        .map_or(u32::MAX, |(_, s)| *s)
}

/// The verdict an applied sample's `status` carries (`None`: not a status the plant sends).
pub fn status_from_wire(status: u32) -> Option<Verdict> {
    STATUSES.iter().find(|(_, s)| *s == status).map(|(v, _)| *v)
}

/// A received command as the plant's gate sees it. A command without a valid controller name
/// or with a hand-over block longer than the block is malformed: its force is made
/// non-finite, so the gate rejects (and counts) it.
pub fn command_from_wire(c: &CommandSample) -> IncomingCommand {
    let named = c.name.as_str().and_then(law_name).is_some();
    let handover = handover_from_wire(&c.handover);
    let valid = named && handover.is_some();
    IncomingCommand {
        k: c.k,
        epoch: c.epoch,
        tau: if valid { c.tau } else { [f64::NAN; 3] },
        gains: c.gains,
        handover: handover.unwrap_or_default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_verdict_has_its_own_status_and_reads_back_from_it() {
        let all = [
            Verdict::Applied,
            Verdict::DeadlineMiss,
            Verdict::Rejected,
            Verdict::Skipped,
        ];
        for v in all {
            assert_ne!(status_to_wire(v), u32::MAX, "{v:?}");
            assert_eq!(status_from_wire(status_to_wire(v)), Some(v));
        }
        assert_eq!(status_from_wire(4), None);
    }

    #[test]
    fn handover_round_trips() {
        let s = asv_controller::PidState {
            integral: [1.0, -2.0, 0.5],
            derivative: [0.1, 0.2, 0.3],
            previous_error: [-1.0, 1.0, 3.0],
            has_previous: true,
            bias: [0.5, -0.25, 0.125],
        };
        let h = Handover::freeze(&s).expect("fits");
        let back = handover_from_wire(&handover_to_wire(&h)).expect("valid");
        assert_eq!(back, h);
        assert_eq!(back.thaw::<asv_controller::PidState>(), Ok(s));
        let empty = handover_to_wire(&Handover::default());
        assert_eq!(empty, HandoverState::default());
        assert_eq!(handover_from_wire(&empty), Some(Handover::default()));
    }

    #[test]
    fn a_command_with_an_overlong_handover_is_rejected() {
        let mut c = CommandSample {
            name: ControllerName::new("pid").expect("fits"),
            tau: [1.0; 3],
            ..Default::default()
        };
        c.handover.len = HandoverState::CAPACITY as u32;
        assert!(command_from_wire(&c).tau.iter().all(|t| t.is_finite()));
        c.handover.len = HandoverState::CAPACITY as u32 + 1;
        assert!(command_from_wire(&c).tau.iter().all(|t| t.is_nan()));
        c.handover.len = u32::MAX;
        assert!(command_from_wire(&c).tau.iter().all(|t| t.is_nan()));
        c.handover.len = 3;
        c.handover.bytes[3] = 1;
        assert!(
            command_from_wire(&c).tau.iter().all(|t| t.is_nan()),
            "a byte after len"
        );
        c.handover.bytes[3] = 0;
        c.handover._pad = 1;
        assert!(
            command_from_wire(&c).tau.iter().all(|t| t.is_nan()),
            "padding"
        );
        c.handover._pad = 0;
        assert!(command_from_wire(&c).tau.iter().all(|t| t.is_finite()));
    }

    #[test]
    fn a_command_without_a_valid_name_is_rejected() {
        let named = |name: &str| CommandSample {
            name: ControllerName::new(name).expect("fits"),
            tau: [1.0; 3],
            ..Default::default()
        };
        assert_eq!(
            command_from_wire(&named("feedback-linearization")).tau,
            [1.0; 3]
        );
        assert!(command_from_wire(&named("Not A Name"))
            .tau
            .iter()
            .all(|t| t.is_nan()));
        let unnamed = CommandSample {
            tau: [1.0; 3],
            ..Default::default()
        };
        assert!(command_from_wire(&unnamed).tau.iter().all(|t| t.is_nan()));
    }
}
