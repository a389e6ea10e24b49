//! The plant's command gate: which command is applied over tick `k` (only the active epoch's,
//! finite and within `±τ_max`), or which failsafe, and why. Pure logic, no clock.

use asv_controller::Handover;
/// The gate's decisions; the plant's crate defines them so that the run folder records the same.
pub use asv_plant::Verdict;

use crate::scenario::Failsafe;

/// A command as the plant receives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IncomingCommand {
    /// Tick it was computed for.
    pub k: u64,
    /// Epoch of the controller instance.
    pub epoch: u32,
    /// Body-frame command (N, N, N·m).
    pub tau: [f64; 3],
    /// Gains it used, log order.
    pub gains: [f64; 9],
    /// The controller's state after computing it (what a restarted instance resumes from).
    pub handover: Handover,
}

/// What the plant applies over tick `k`, with the gains and producer it is logged with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AppliedCommand {
    /// Tick.
    pub k: u64,
    /// The force applied.
    pub tau: [f64; 3],
    /// Epoch of the command applied (of the last accepted one under a failsafe).
    pub epoch: u32,
    /// Gains logged with the row.
    pub gains: [f64; 9],
    /// Why.
    pub verdict: Verdict,
    /// Tick of the accepted command whose force this is (`None` before the first one).
    pub source_tick: Option<u64>,
    /// That command's hand-over state.
    pub handover: Handover,
}

/// Decides, tick by tick, what the plant applies: only commands of the active epoch for the
/// current tick, finite and within `±τ_max`; otherwise the failsafe (hold the last accepted
/// command, or zero).
#[derive(Debug, Clone)]
pub struct CommandGate {
    tau_max: [f64; 3],
    failsafe: Failsafe,
    active_epoch: u32,
    /// Scheduled switches `(from_tick, epoch)`, sorted by tick.
    switches: Vec<(u64, u32)>,
    last: AppliedCommand,
    deadline_misses: u64,
    rejected: u64,
    skipped: u64,
}

impl CommandGate {
    /// A gate accepting `epoch` first; before any command, the failsafe holds zero.
    pub fn new(tau_max: [f64; 3], failsafe: Failsafe, epoch: u32) -> Self {
        Self {
            tau_max,
            failsafe,
            active_epoch: epoch,
            switches: Vec::new(),
            last: AppliedCommand {
                k: 0,
                tau: [0.0; 3],
                epoch,
                gains: [0.0; 9],
                verdict: Verdict::DeadlineMiss,
                source_tick: None,
                handover: Handover::default(),
            },
            deadline_misses: 0,
            rejected: 0,
            skipped: 0,
        }
    }

    /// From tick `from_tick` on, only `epoch` is accepted.
    pub fn schedule_switch(&mut self, epoch: u32, from_tick: u64) {
        self.switches.push((from_tick, epoch));
        self.switches.sort_by_key(|(tick, _)| *tick);
    }

    /// The epoch accepted at tick `k`.
    pub fn active_epoch(&self, k: u64) -> u32 {
        self.switches
            .iter()
            .rev()
            .find(|(from, _)| *from <= k)
            .map_or(self.active_epoch, |(_, e)| *e)
    }

    /// Whether a received command is for tick `k` from the epoch active then (anything else is
    /// stale or from an inactive instance and is dropped unseen).
    pub fn is_for(&self, k: u64, cmd: &IncomingCommand) -> bool {
        cmd.k == k && cmd.epoch == self.active_epoch(k)
    }

    /// The command applied over tick `k`, given what arrived by the deadline.
    pub fn decide(&mut self, k: u64, cmd: Option<&IncomingCommand>) -> AppliedCommand {
        self.enter(k);
        let verdict = match cmd {
            Some(c) if self.is_for(k, c) => {
                let in_range = c
                    .tau
                    .iter()
                    .zip(&self.tau_max)
                    .all(|(t, m)| t.is_finite() && t.abs() <= *m);
                if in_range {
                    self.last = AppliedCommand {
                        k,
                        tau: c.tau,
                        epoch: c.epoch,
                        gains: c.gains,
                        verdict: Verdict::Applied,
                        source_tick: Some(k),
                        handover: c.handover,
                    };
                    return self.last;
                }
                self.rejected += 1;
                Verdict::Rejected
            }
            _ => {
                self.deadline_misses += 1;
                Verdict::DeadlineMiss
            }
        };
        self.failsafe_for(k, verdict)
    }

    /// Tick `k` is skipped (the plant is behind its schedule): the failsafe, without a
    /// command, counted apart from deadline misses.
    pub fn skip(&mut self, k: u64) -> AppliedCommand {
        self.enter(k);
        self.skipped += 1;
        self.failsafe_for(k, Verdict::Skipped)
    }

    /// Tick `k` begins: the epoch scheduled for it becomes the active one.
    fn enter(&mut self, k: u64) {
        self.active_epoch = self.active_epoch(k);
        self.switches.retain(|(from, _)| *from > k);
    }

    fn failsafe_for(&self, k: u64, verdict: Verdict) -> AppliedCommand {
        let tau = match self.failsafe {
            Failsafe::Hold => self.last.tau,
            Failsafe::Zero => [0.0; 3],
        };
        AppliedCommand {
            k,
            tau,
            verdict,
            ..self.last
        }
    }

    /// Ticks skipped because the plant was behind its schedule.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Ticks without an acceptable command by the deadline.
    pub fn deadline_misses(&self) -> u64 {
        self.deadline_misses
    }

    /// Commands refused as non-finite or out of range.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// The last accepted command.
    pub fn last_accepted(&self) -> &AppliedCommand {
        &self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(k: u64, epoch: u32, tau: [f64; 3]) -> IncomingCommand {
        IncomingCommand {
            k,
            epoch,
            tau,
            gains: [1.0; 9],
            handover: Handover::default(),
        }
    }

    #[test]
    fn gate_applies_holds_and_rejects() {
        let mut g = CommandGate::new([10.0, 10.0, 2.0], Failsafe::Hold, 1);
        let a = g.decide(0, Some(&cmd(0, 1, [1.0, 2.0, 0.5])));
        assert_eq!((a.verdict, a.tau), (Verdict::Applied, [1.0, 2.0, 0.5]));
        // Missing: hold the last accepted.
        let a = g.decide(1, None);
        assert_eq!((a.verdict, a.tau), (Verdict::DeadlineMiss, [1.0, 2.0, 0.5]));
        // Stale tick: counts as missing.
        let a = g.decide(2, Some(&cmd(1, 1, [3.0, 0.0, 0.0])));
        assert_eq!(a.verdict, Verdict::DeadlineMiss);
        // Non-finite and out of range: rejected, failsafe applied.
        let a = g.decide(3, Some(&cmd(3, 1, [f64::NAN, 0.0, 0.0])));
        assert_eq!((a.verdict, a.tau), (Verdict::Rejected, [1.0, 2.0, 0.5]));
        let a = g.decide(4, Some(&cmd(4, 1, [0.0, 0.0, 2.5])));
        assert_eq!(a.verdict, Verdict::Rejected);
        assert_eq!((g.deadline_misses(), g.rejected()), (2, 2));
        // Exactly at the limit is fine (the controller clamps to it).
        assert_eq!(
            g.decide(5, Some(&cmd(5, 1, [10.0, -10.0, 2.0]))).verdict,
            Verdict::Applied
        );
    }

    #[test]
    fn gate_remembers_the_source_of_a_held_command() {
        let mut g = CommandGate::new([10.0; 3], Failsafe::Hold, 1);
        assert_eq!(g.decide(0, None).source_tick, None);
        let mut c = cmd(1, 1, [1.0, 2.0, 3.0]);
        c.handover = Handover::from_parts(7, 1, &[5, 2, 1]).expect("fits");
        let a = g.decide(1, Some(&c));
        assert_eq!((a.source_tick, a.handover), (Some(1), c.handover));
        // Held over a miss and a skip: the force, its source tick and state are the accepted
        // command's; only the verdicts differ, and each is counted apart.
        let a = g.decide(2, None);
        assert_eq!((a.k, a.source_tick, a.tau), (2, Some(1), [1.0, 2.0, 3.0]));
        let a = g.skip(3);
        assert_eq!(
            (a.verdict, a.source_tick, a.handover),
            (Verdict::Skipped, Some(1), c.handover)
        );
        assert_eq!((g.deadline_misses(), g.skipped(), g.rejected()), (2, 1, 0));
    }

    #[test]
    fn gate_with_zero_failsafe_applies_zero() {
        let mut g = CommandGate::new([10.0; 3], Failsafe::Zero, 1);
        g.decide(0, Some(&cmd(0, 1, [1.0, 1.0, 1.0])));
        assert_eq!(g.decide(1, None).tau, [0.0; 3]);
    }

    #[test]
    fn gate_accepts_only_the_active_epoch() {
        let mut g = CommandGate::new([10.0; 3], Failsafe::Hold, 1);
        g.schedule_switch(2, 5);
        assert!(g.is_for(4, &cmd(4, 1, [0.0; 3])));
        assert!(!g.is_for(4, &cmd(4, 2, [0.0; 3])));
        assert_eq!(
            g.decide(4, Some(&cmd(4, 2, [1.0; 3]))).verdict,
            Verdict::DeadlineMiss
        );
        assert!(g.is_for(5, &cmd(5, 2, [0.0; 3])));
        assert_eq!(
            g.decide(5, Some(&cmd(5, 1, [1.0; 3]))).verdict,
            Verdict::DeadlineMiss
        );
        let a = g.decide(6, Some(&cmd(6, 2, [1.0; 3])));
        assert_eq!((a.verdict, a.epoch), (Verdict::Applied, 2));
    }
}
