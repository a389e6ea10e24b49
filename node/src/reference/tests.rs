//! The reference loop driven by a fake plant's progress and the [`ManualClock`].

use anyhow::Result;
use asv_ipc::samples::{ReferenceSample, StateSample};

use super::*;
use crate::tick::{Clock, ManualClock};

/// A plant that advances `per_look` ticks between two looks at its progress, then ends.
struct FakePorts {
    per_look: u64,
    ticks: u64,
    plant_at: u64,
    published: Vec<ReferenceSample>,
    /// How far ahead of the plant each sample was published.
    ahead: Vec<u64>,
    notified: u32,
}

impl ReferencePorts for FakePorts {
    fn wait_for_start(&mut self) -> Result<u64> {
        Ok(0)
    }
    fn publish(&mut self, reference: ReferenceSample) -> Result<()> {
        self.ahead.push(reference.k.saturating_sub(self.plant_at));
        self.published.push(reference);
        Ok(())
    }
    fn notify(&mut self) -> Result<()> {
        self.notified += 1;
        Ok(())
    }
    fn refresh(&mut self) -> Result<()> {
        Ok(())
    }
    fn drain_progress(&mut self, f: &mut dyn FnMut(StateSample)) -> Result<()> {
        self.plant_at = (self.plant_at + self.per_look).min(self.ticks);
        f(StateSample {
            k: self.plant_at,
            flags: if self.plant_at == self.ticks {
                StateSample::FLAG_FINAL
            } else {
                0
            },
            ..Default::default()
        });
        Ok(())
    }
    fn stop_requested(&mut self) -> Result<bool> {
        Ok(false)
    }
    fn terminated(&self) -> bool {
        false
    }
}

fn lemniscate() -> crate::scenario::Scenario {
    let text = include_str!("../../../config/lemniscate.toml");
    crate::scenario::Scenario::parse(std::path::Path::new("l.toml"), text)
        .expect("the shipped scenario is valid")
}

/// Runs the loop over 3,000 ticks against a plant 100 ticks further at every look; the fake
/// ports afterwards and the time on the manual clock.
fn run_fake(poll_ns: u64, period_ns: Option<u64>) -> (FakePorts, u64) {
    let scenario = lemniscate();
    let reference = scenario.reference();
    let ticks = 3_000;
    let ports = FakePorts {
        per_look: 100,
        ticks,
        plant_at: 0,
        published: Vec::new(),
        ahead: Vec::new(),
        notified: 0,
    };
    let clock = ManualClock::at(0);
    let opts = ReferenceLoopOptions {
        ticks,
        lookahead: 512,
        poll_ns,
        period_ns,
    };
    let time_of = |k| scenario.time_of(k);
    let mut l = ReferenceLoop::new(&reference, &time_of, ports, &clock, opts);
    l.run().expect("runs to the final state");
    (l.into_ports(), clock.now_ns())
}

/// Every tick's reference is published once, in order, with the library's values, never more
/// than the look-ahead beyond the plant, in batches (one wake-up per look, not per tick).
#[test]
fn every_reference_is_published_once_in_order_within_the_lookahead() {
    let (p, now) = run_fake(1_000_000, None);
    let ks: Vec<u64> = p.published.iter().map(|r| r.k).collect();
    assert_eq!(ks, (0..3_000).collect::<Vec<_>>());
    assert!(
        p.ahead.iter().all(|a| *a <= 512),
        "max ahead {:?}",
        p.ahead.iter().max()
    );
    let scenario = lemniscate();
    let reference = scenario.reference();
    for r in [&p.published[0], &p.published[1234], &p.published[2999]] {
        let want = reference.at(scenario.time_of(r.k));
        assert_eq!(
            (r.eta_ref, r.eta_ref_dot, r.eta_ref_ddot),
            (want.eta, want.eta_dot, want.eta_ddot)
        );
    }
    // 30 looks at a plant 100 ticks further each time, plus the first batch.
    assert_eq!(p.notified, 31);
    assert_eq!(now, 30 * 1_000_000, "slept one poll period per look");
}

/// Realtime: every look is moved to the middle of a tick (t0 + 5 ms + n·10 ms), after at
/// least the poll period, so the generator never wakes at t_k with plant and controller.
#[test]
fn realtime_looks_happen_in_the_middle_of_a_tick() {
    let (p, now) = run_fake(50_000_000, Some(10_000_000));
    assert_eq!(p.published.len(), 3_000);
    // 30 looks: the first at 55 ms (the first middle after 50 ms), then every 50 ms.
    assert_eq!(now, 5_000_000 + 30 * 50_000_000);
}
