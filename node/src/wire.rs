//! Conversions between the domain types of the pure libraries and the wire samples of
//! `asv-ipc`, in one place so every process encodes and decodes identically.

use asv_controller::{Command, PidState};
use asv_ipc::samples::{AppliedSample, CommandSample, ControllerName, HandoverState};

use crate::gate::IncomingCommand;

/// The controller's hand-over state on the wire.
pub fn handover_to_wire(s: &PidState) -> HandoverState {
    HandoverState {
        integral: s.integral,
        derivative_filtered: s.derivative,
        previous_error: s.previous_error,
        has_previous: u32::from(s.has_previous),
        _pad: 0,
        bias: s.bias,
    }
}

/// The hand-over state back, for a standby controller taking over.
pub fn handover_from_wire(h: &HandoverState) -> PidState {
    PidState {
        integral: h.integral,
        derivative: h.derivative_filtered,
        previous_error: h.previous_error,
        has_previous: h.has_previous != 0,
        bias: h.bias,
    }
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
    state: &PidState,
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

/// The applied sample's `status` for the plant's verdict.
pub fn status_to_wire(verdict: crate::gate::Verdict) -> u32 {
    use crate::gate::Verdict;
    match verdict {
        Verdict::Applied => AppliedSample::STATUS_APPLIED,
        Verdict::DeadlineMiss => AppliedSample::STATUS_FAILSAFE_DEADLINE_MISS,
        Verdict::Rejected => AppliedSample::STATUS_FAILSAFE_REJECTED,
        Verdict::Skipped => AppliedSample::STATUS_SKIPPED,
    }
}

/// A received command as the plant's gate sees it. A command without a valid controller name
/// is malformed: its force is made non-finite, so the gate rejects (and counts) it.
pub fn command_from_wire(c: &CommandSample) -> IncomingCommand {
    let named = c.name.as_str().and_then(law_name).is_some();
    IncomingCommand {
        k: c.k,
        epoch: c.epoch,
        tau: if named { c.tau } else { [f64::NAN; 3] },
        gains: c.gains,
        handover: handover_from_wire(&c.handover),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn handover_round_trips() {
        let s = PidState {
            integral: [1.0, -2.0, 0.5],
            derivative: [0.1, 0.2, 0.3],
            previous_error: [-1.0, 1.0, 3.0],
            has_previous: true,
            bias: [0.5, -0.25, 0.125],
        };
        assert_eq!(handover_from_wire(&handover_to_wire(&s)), s);
        assert_eq!(
            handover_from_wire(&handover_to_wire(&PidState::default())),
            PidState::default()
        );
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
