//! The shipped scenarios as the tests need them, from the files themselves (compiled in, so
//! nothing is read at run time) through the loader every process uses: the plant, the
//! reference and the PID the law is compared against, and this law's table.

#![allow(dead_code)] // each test file uses part of it

use std::path::Path;

use asv_controller::{ControlInput, Controller};
use asv_fl_controller::{FeedbackLinearization, Table, NAME};
use asv_node::scenario::Scenario;
use asv_plant::Plant;

/// The circular scenario file.
pub const CIRCULAR: &str = include_str!("../../../../config/circular.toml");
/// The lemniscate scenario file.
pub const LEMNISCATE: &str = include_str!("../../../../config/lemniscate.toml");

/// A shipped scenario and the law's table in it.
pub struct Case {
    pub scenario: Scenario,
    pub table: Table,
}

impl Case {
    /// The scenario as every process loads it, and the law's table in it.
    pub fn parse(text: &str) -> Case {
        let scenario =
            Scenario::parse(Path::new("scenario.toml"), text).expect("a shipped scenario is valid");
        let table = scenario.external(NAME).expect("the law's table is valid");
        Case { scenario, table }
    }

    /// The law with `table`'s gains.
    pub fn law(&self, table: &Table) -> FeedbackLinearization {
        let c = &self.scenario.controller.pid;
        let settings = table
            .validate(c.bumpless_time_constant)
            .expect("valid gains");
        FeedbackLinearization::new(self.scenario.model().clone(), c.tau_max, settings)
    }

    /// The law with the scenario's gains.
    pub fn shipped_law(&self) -> FeedbackLinearization {
        self.law(&self.table)
    }

    /// The input of tick `k` for the plant's current state.
    pub fn input(&self, k: u64, plant: &Plant) -> ControlInput {
        let s = plant.state();
        let r = self.scenario.reference().at(self.scenario.time_of(k));
        ControlInput {
            k,
            dt: self.scenario.dt,
            eta: s.eta.into(),
            nu: s.nu.into(),
            eta_ref: r.eta,
            eta_ref_dot: r.eta_dot,
            eta_ref_ddot: r.eta_ddot,
        }
    }
}

/// Position and heading RMSE of a whole run, as `metrics.json` computes them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rmse {
    pub position: f64,
    pub psi: f64,
}

/// Runs `case` under the law `make` gives through the controller runtime, in process
/// ([`asv_node::testing`]: the loop's order, the plant's gate), and returns its RMSE.
pub fn run<C: Controller>(case: &Case, make: impl FnMut() -> C) -> Rmse {
    let run =
        asv_node::testing::run(&case.scenario, &Default::default(), make).expect("the law runs");
    assert_eq!(run.ticks.len() as u64, case.scenario.ticks());
    let (mut sq_pos, mut sq_psi) = (0.0, 0.0);
    for t in &run.ticks {
        let planar = t.error[0].hypot(t.error[1]);
        sq_pos += planar * planar;
        sq_psi += t.error[2] * t.error[2];
    }
    let n = run.ticks.len() as f64;
    Rmse {
        position: (sq_pos / n).sqrt(),
        psi: (sq_psi / n).sqrt(),
    }
}
