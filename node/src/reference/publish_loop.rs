//! The reference generator's loop over [`ReferencePorts`] and a [`Clock`]: keep `ref_k`
//! published up to `lookahead` ticks beyond the plant's newest state, in batches.

use anyhow::{bail, Result};
use asv_ipc::samples::ReferenceSample;
use asv_reference::Reference;

use super::ports::ReferencePorts;
use crate::tick::Clock;

/// How the loop runs.
#[derive(Debug, Clone, Copy)]
pub struct ReferenceLoopOptions {
    /// Ticks of the run.
    pub ticks: u64,
    /// How far ahead of the plant's newest state to publish, ticks.
    pub lookahead: u64,
    /// How often to look at the plant's progress, ns.
    pub poll_ns: u64,
    /// Realtime: the tick period, ns; each look is then moved to the middle of a tick, when
    /// plant and controller are idle. `None` (lockstep): every `poll_ns`.
    pub period_ns: Option<u64>,
}

/// The reference generator's loop.
pub struct ReferenceLoop<'a, P: ReferencePorts, K: Clock> {
    reference: &'a Reference,
    time_of: &'a dyn Fn(u64) -> f64,
    ports: P,
    clock: &'a K,
    opts: ReferenceLoopOptions,
}

impl<'a, P: ReferencePorts, K: Clock> ReferenceLoop<'a, P, K> {
    /// A loop publishing `reference` at the times `time_of(k)` of the run's ticks.
    pub fn new(
        reference: &'a Reference,
        time_of: &'a dyn Fn(u64) -> f64,
        ports: P,
        clock: &'a K,
        opts: ReferenceLoopOptions,
    ) -> Self {
        Self {
            reference,
            time_of,
            ports,
            clock,
            opts,
        }
    }

    /// Its ports (tests look at what it published).
    pub fn ports(&self) -> &P {
        &self.ports
    }

    /// Its ports, once it is done (tests keep what it published).
    pub fn into_ports(self) -> P {
        self.ports
    }

    /// Waits for the start and publishes until the plant's final state (or a stop).
    pub fn run(&mut self) -> Result<()> {
        let t0 = self.ports.wait_for_start()?;
        let mut next = 0u64; // next tick to publish
        let mut seen = 0u64; // latest tick the plant has published a state for
        let mut done = false;
        loop {
            let target = (seen + self.opts.lookahead).min(self.opts.ticks);
            let published = next < target;
            while next < target {
                let r = self.reference.at((self.time_of)(next));
                self.ports.publish(ReferenceSample {
                    k: next,
                    eta_ref: r.eta,
                    eta_ref_dot: r.eta_dot,
                    eta_ref_ddot: r.eta_ddot,
                    t_publish_ns: self.clock.now_ns(),
                })?;
                next += 1;
            }
            if !published {
                // A controller started late (swap, restart) gets its history on a send;
                // there may be none coming, so serve it now.
                self.ports.refresh()?;
            }
            self.ports.notify()?;
            if done {
                return Ok(());
            }
            if self.ports.terminated() {
                bail!("terminated");
            }
            if self.ports.stop_requested()? {
                return Ok(());
            }
            let next = self.clock.now_ns() + self.opts.poll_ns;
            self.clock.sleep_until_ns(match self.opts.period_ns {
                Some(period) => asv_ipc::next_mid_tick_ns(t0, period, next),
                None => next,
            });
            self.ports.drain_progress(&mut |s| {
                seen = seen.max(s.k);
                done |= s.is_final();
            })?;
        }
    }
}
