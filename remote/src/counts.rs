//! What the bridge forwarded, received and refused, written as JSON to `--stats`.

use serde::Serialize;

use crate::wire::Refusal;

/// One counter per key.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct PerKey {
    pub state: u64,
    pub reference: u64,
    pub control: u64,
    pub command: u64,
    pub ready: u64,
    pub onboard_command: u64,
    pub applied: u64,
    /// Swap and join requests.
    pub swap: u64,
}

impl PerKey {
    fn add(&mut self, o: &PerKey) {
        self.state += o.state;
        self.reference += o.reference;
        self.control += o.control;
        self.command += o.command;
        self.ready += o.ready;
        self.onboard_command += o.onboard_command;
        self.applied += o.applied;
        self.swap += o.swap;
    }
}

/// One counter per [`Refusal`] kind, plus messages dropped because a bounded queue was full.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Refused {
    pub size: u64,
    pub magic: u64,
    pub version: u64,
    pub run: u64,
    pub non_finite: u64,
    pub stale: u64,
    pub flood: u64,
    pub forged: u64,
    pub epoch: u64,
    /// Swap requests to start a program or read a file of the vessel's host.
    #[serde(rename = "unsafe")]
    pub unsafe_swap: u64,
    /// Dropped unread: the inbound queue was full.
    pub queue_full: u64,
}

impl Refused {
    /// Counts one refusal of kind `r`.
    pub fn count(&mut self, r: &Refusal) {
        let slot = match r {
            Refusal::Size { .. } => &mut self.size,
            Refusal::Magic => &mut self.magic,
            Refusal::Version { .. } => &mut self.version,
            Refusal::Run { .. } => &mut self.run,
            Refusal::NonFinite => &mut self.non_finite,
            Refusal::Stale { .. } => &mut self.stale,
            Refusal::Flood => &mut self.flood,
            Refusal::Forged => &mut self.forged,
            Refusal::Epoch { .. } => &mut self.epoch,
            Refusal::Unsafe => &mut self.unsafe_swap,
        };
        *slot += 1;
    }

    fn add(&mut self, o: &Refused) {
        self.size += o.size;
        self.magic += o.magic;
        self.version += o.version;
        self.run += o.run;
        self.non_finite += o.non_finite;
        self.stale += o.stale;
        self.flood += o.flood;
        self.forged += o.forged;
        self.epoch += o.epoch;
        self.unsafe_swap += o.unsafe_swap;
        self.queue_full += o.queue_full;
    }
}

/// The bridge's counters; each thread keeps its own and they are merged at exit.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Counts {
    /// Samples put onto the other side (zenoh or iceoryx2).
    pub forwarded: PerKey,
    /// Samples that arrived from zenoh, good or not.
    pub received: PerKey,
    /// Inbound samples not forwarded, by reason.
    pub refused: Refused,
}

impl Counts {
    /// Adds another thread's counters.
    pub fn merge(&mut self, o: &Counts) {
        self.forwarded.add(&o.forwarded);
        self.received.add(&o.received);
        self.refused.add(&o.refused);
    }

    /// The JSON written to `--stats`.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_names_every_kind() {
        let mut c = Counts::default();
        c.refused.count(&Refusal::Flood);
        c.refused.count(&Refusal::NonFinite);
        let mut total = Counts::default();
        total.merge(&c);
        total.merge(&c);
        let v: serde_json::Value = serde_json::from_str(&total.to_json()).expect("json");
        assert_eq!(v["refused"]["flood"], 2);
        assert_eq!(v["refused"]["non_finite"], 2);
        assert_eq!(v["forwarded"]["state"], 0);
        assert_eq!(v["received"]["command"], 0);
    }
}
