//! The [`Controller`] trait: what every control law of the loop is, built-in or written by a
//! user. `asv simulate` and the controller processes (`asv_node::run_controller`) drive a law
//! only through it, so a law behaves the same in process and across processes.

pub use crate::handover::Handover;
use crate::pid::Command;

/// Longest controller name, bytes (it travels in every command sample).
pub const MAX_NAME_LEN: usize = 32;

/// Whether `name` can name a controller in `log.csv`'s `controller` column: 1 to
/// [`MAX_NAME_LEN`] bytes of lowercase ASCII letters, digits and `-`, starting with a letter.
pub fn is_valid_name(name: &str) -> bool {
    let b = name.as_bytes();
    (1..=MAX_NAME_LEN).contains(&b.len())
        && b[0].is_ascii_lowercase()
        && b.iter()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || *c == b'-')
}

/// What a controller knows at tick `k`: `state_k` and `ref_k` (SPEC §5).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlInput {
    /// Tick number.
    pub k: u64,
    /// Sampling time `T_s`, s.
    pub dt: f64,
    /// Pose `η = [x, y, ψ]` at `t_k` (m, m, rad; earth frame).
    pub eta: [f64; 3],
    /// Body velocities `ν = [u, v, r]` at `t_k` (m/s, m/s, rad/s).
    pub nu: [f64; 3],
    /// Reference pose `η_d` (m, m, rad).
    pub eta_ref: [f64; 3],
    /// Its time derivative `η̇_d` (m/s, m/s, rad/s).
    pub eta_ref_dot: [f64; 3],
    /// Its second derivative `η̈_d` (m/s², m/s², rad/s²).
    pub eta_ref_ddot: [f64; 3],
}

/// The instance a controller takes over from at a swap: what it published with its command
/// for the tick before.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Predecessor<'a> {
    /// Its name (`pid`, `fuzzy-pid`, or a user's law).
    pub name: &'a str,
    /// Its hand-over state after that tick.
    pub handover: Handover,
    /// Its command for that tick, `τ` (N, N, N·m; body frame).
    pub tau: [f64; 3],
}

/// A trajectory-tracking control law: state and reference in, command out, once per tick.
///
/// A law is pure (no I/O, no clock, no allocation per tick). Besides [`Controller::step`] it
/// says how to continue a loop it did not start: after another instance ([`take_over`]) or
/// after a failure ([`resume`]); the node runtime calls these, never the law itself.
///
/// [`take_over`]: Controller::take_over
/// [`resume`]: Controller::resume
pub trait Controller {
    /// The name in `log.csv`'s `controller` column (see [`is_valid_name`]).
    fn name(&self) -> &str;

    /// One tick: the command `τ_k` (saturated), the gains it used and the tracking error.
    fn step(&mut self, input: &ControlInput) -> Command;

    /// The hand-over state after the last step (export): the law's own state, frozen
    /// ([`Handover::freeze`] of a [`Freezable`](crate::Freezable) type), or the empty block.
    fn handover(&self) -> Handover;

    /// Continues from a hand-over state of the same law (import): whether the block was this
    /// law's and is now its state. A block of another layout or version, or one that does not
    /// thaw ([`Handover::thaw`]), is refused (`false`) and the state left as it was.
    fn restore(&mut self, handover: &Handover) -> bool;

    /// Takes over the loop from `previous` at the first tick this instance commands, so that
    /// the command does not jump (bumpless transfer). The default continues from the same
    /// law's state when `previous` has this law's name and its block restores, and otherwise
    /// (another law, another version of this one's block) starts from its last command as
    /// [`Controller::resume`] does.
    fn take_over(&mut self, previous: &Predecessor<'_>, input: &ControlInput) {
        if !(previous.name == self.name() && self.restore(&previous.handover)) {
            self.resume(input, &previous.tau);
        }
    }

    /// Follows the hand-over state of tick `k`'s accepted command while this instance waits
    /// to take over after a failure (from the plant's applied samples). Default: ignored.
    fn seed(&mut self, _k: u64, _handover: &Handover) {}

    /// Follows tick `input.k` of a loop this instance does not command yet (a standby), so
    /// that its filters are warm when it takes over. Default: ignored.
    fn observe(&mut self, _input: &ControlInput) {}

    /// Starts commanding a loop whose previous instance failed: the next [`Controller::step`]
    /// for `input` must return `tau_applied`, the command the plant holds (or zero), and the
    /// law continues smoothly from there.
    fn resume(&mut self, input: &ControlInput, tau_applied: &[f64; 3]);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_checked() {
        for ok in ["pid", "fuzzy-pid", "feedback-linearization", "a2"] {
            assert!(is_valid_name(ok), "{ok}");
        }
        for bad in [
            "",
            "Pid",
            "2pid",
            "-x",
            "a b",
            "a_b",
            "pid#1",
            &"a".repeat(33),
        ] {
            assert!(!is_valid_name(bad), "{bad}");
        }
        assert!(is_valid_name(&"a".repeat(32)));
    }
}
