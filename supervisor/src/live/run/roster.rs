//! The run's controllers and what each is doing, for `asv status` (its registry entry): the
//! active one, standbys, the fallback, controllers joined from ashore, and those gone.

use super::epochs::Origin;
use super::supervisor::Supervisor;
use crate::live::children::Role;
use crate::live::registry::{ControllerState, MAX_LISTED_CONTROLLERS};

impl Supervisor<'_> {
    /// Every controller epoch with its state, the active one always among them, else the
    /// newest [`MAX_LISTED_CONTROLLERS`].
    pub(super) fn roster(&self, active: u32, tick: u64) -> Vec<ControllerState> {
        let mut all: Vec<ControllerState> = self
            .epochs
            .iter()
            .map(|e| ControllerState {
                controller: match self.name_of(e.epoch) {
                    Some(name) => format!("{name}#{}", e.epoch),
                    None => format!("#{}", e.epoch),
                },
                state: self
                    .state_of(e.epoch, e.origin, e.activate_at, active, tick)
                    .into(),
                origin: origin_word(e.origin).into(),
                pid: self.process_of(e.epoch),
            })
            .collect();
        while all.len() > MAX_LISTED_CONTROLLERS {
            // The oldest that is not the active one goes first.
            let i = all.iter().position(|c| c.state != "active").unwrap_or(0);
            all.remove(i);
        }
        all
    }

    fn state_of(
        &self,
        epoch: u32,
        origin: Origin,
        activate_at: Option<u64>,
        active: u32,
        tick: u64,
    ) -> &'static str {
        if epoch == active {
            return "active";
        }
        if origin == Origin::Remote {
            let joined = self
                .joined
                .iter()
                .any(|j| j.epoch == epoch && j.name.is_some());
            return if joined { "joined" } else { "ended" };
        }
        if self.process_of(epoch).is_none() {
            return "ended";
        }
        let waiting = self.pending.as_ref().is_some_and(|p| p.epoch == epoch)
            || activate_at.is_some_and(|t| t > tick);
        match (self.fallback == Some(epoch), waiting, epoch > active) {
            (true, _, _) => "fallback",
            (false, true, _) | (false, false, true) => "standby",
            (false, false, false) => "leaving",
        }
    }

    /// The pid of controller `epoch`'s process while it runs.
    fn process_of(&self, epoch: u32) -> Option<u32> {
        self.guard
            .children
            .iter()
            .find(|c| c.role == Role::Controller && c.epoch == epoch && c.exit.is_none())
            .and_then(|c| u32::try_from(c.pid).ok())
    }
}

fn origin_word(o: Origin) -> &'static str {
    match o {
        Origin::Initial => "initial",
        Origin::Swap => "swap",
        Origin::Restart => "restart",
        Origin::Remote => "remote",
        Origin::Fallback => "fallback",
    }
}
