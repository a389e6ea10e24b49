//! The shipped scenarios as the tests need them, read from the files themselves (compiled in,
//! so nothing is read at run time): the vessel through the plant crate's own types, the
//! reference, the PID the law is compared against, and this law's table.
//!
//! A test-only reader: the supervisor's scenario loader is the authority; this one takes the
//! few tables the comparison needs and trusts them, as they are the repository's own files.

#![allow(dead_code)] // each test file uses part of it

use asv_controller::{ControlInput, Controller, ControllerConfig, FuzzyConfig, Gains, PidConfig};
use asv_fl_controller::{FeedbackLinearization, Table, TABLE};
use asv_plant::{DisturbanceSpec, Plant, PlantOptions, VesselModel, VesselParams, VesselState};
use asv_reference::{Reference, Trajectory};
use serde::de::DeserializeOwned;

/// The circular scenario file.
pub const CIRCULAR: &str = include_str!("../../../../config/circular.toml");
/// The lemniscate scenario file.
pub const LEMNISCATE: &str = include_str!("../../../../config/lemniscate.toml");

/// A scenario, as far as the comparison needs it.
pub struct Case {
    pub name: String,
    pub dt: f64,
    pub ticks: u64,
    pub model: VesselModel,
    pub initial: VesselState,
    pub disturbance: DisturbanceSpec,
    pub substeps: u32,
    pub reference: Reference,
    pub controller: ControllerConfig,
    /// `[external.feedback-linearization]`, if the file has it.
    pub table: Option<Table>,
}

fn get<T: DeserializeOwned>(root: &toml::Value, path: &str) -> T {
    let mut v = root;
    for part in path.split('.') {
        v = v
            .get(part)
            .unwrap_or_else(|| panic!("{path} is in the file"));
    }
    v.clone()
        .try_into()
        .unwrap_or_else(|e| panic!("{path} has the expected shape: {e}"))
}

impl Case {
    pub fn parse(text: &str) -> Case {
        let root: toml::Value = toml::from_str(text).expect("a shipped scenario parses");
        let dt: f64 = get(&root, "simulation.dt");
        let duration: f64 = get(&root, "simulation.duration");
        let vessel: VesselParams = get(&root, "vessel");
        let bumpless = root
            .get("controller")
            .and_then(|c| c.get("bumpless_time_constant"))
            .map_or(1.0, |v| v.as_float().expect("a number"));
        let table = root
            .get("external")
            .and_then(|e| e.get(&TABLE["external.".len()..]))
            .map(|t| t.clone().try_into().expect("the law's table parses"));
        Case {
            name: get(&root, "name"),
            dt,
            ticks: (duration / dt).round() as u64,
            model: VesselModel::new(vessel).expect("the paper's vessel is physical"),
            initial: VesselState::new(get(&root, "initial.eta"), get(&root, "initial.nu")),
            disturbance: get(&root, "disturbance"),
            substeps: get(&root, "simulation.substeps"),
            reference: Reference::new(get::<Trajectory>(&root, "reference")),
            controller: ControllerConfig {
                pid: PidConfig {
                    dt,
                    tau_max: get(&root, "controller.tau_max"),
                    derivative_bandwidth: get(&root, "controller.derivative_bandwidth"),
                    bumpless_time_constant: bumpless,
                },
                gains: get::<Gains>(&root, "controller.gains"),
                fuzzy: get::<FuzzyConfig>(&root, "controller.fuzzy"),
            },
            table,
        }
    }

    pub fn plant(&self) -> Plant {
        Plant::new(
            self.model.clone(),
            self.initial,
            self.disturbance,
            PlantOptions {
                dt: self.dt,
                substeps: self.substeps,
            },
        )
    }

    /// The law with `table`'s gains.
    pub fn law(&self, table: &Table) -> FeedbackLinearization {
        let settings = table
            .validate(self.controller.pid.bumpless_time_constant)
            .expect("valid gains");
        FeedbackLinearization::new(self.model.clone(), self.controller.pid.tau_max, settings)
    }

    /// The input of tick `k` for the plant's current state.
    pub fn input(&self, k: u64, plant: &Plant) -> ControlInput {
        let s = plant.state();
        let r = self.reference.at(k as f64 * self.dt);
        ControlInput {
            k,
            dt: self.dt,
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

/// Runs `case` under `controller` in process, in the loop's order (state, reference,
/// command, one plant step), and returns its RMSE.
pub fn run(case: &Case, controller: &mut dyn Controller) -> Rmse {
    let mut plant = case.plant();
    let (mut sq_pos, mut sq_psi) = (0.0, 0.0);
    for k in 0..case.ticks {
        let cmd = controller.step(&case.input(k, &plant));
        let planar = cmd.error[0].hypot(cmd.error[1]);
        sq_pos += planar * planar;
        sq_psi += cmd.error[2] * cmd.error[2];
        plant.step(cmd.tau);
    }
    let n = case.ticks as f64;
    Rmse {
        position: (sq_pos / n).sqrt(),
        psi: (sq_psi / n).sqrt(),
    }
}
