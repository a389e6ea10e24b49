//! The whole loop in one process, from the same libraries the processes use: the determinism
//! reference every multi-process run is compared against byte for byte.

use asv_controller::{ControlInput, Controller, ControllerKind, Predecessor};

use asv_node::scenario::Scenario;
use asv_run_folder::record::{ControllerLabel, TickRecord};

pub use asv_node::scenario::ScheduledSwap;

/// Options of an in-process run.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOptions {
    /// Controller that starts the run (epoch 1).
    pub controller: ControllerKind,
    /// Swaps, in tick order; each starts a new epoch that takes over bumplessly.
    pub swaps: Vec<ScheduledSwap>,
}

impl SimOptions {
    /// A run of one controller, no swaps.
    pub fn single(controller: ControllerKind) -> Self {
        Self {
            controller,
            swaps: Vec::new(),
        }
    }
}

/// Runs the scenario in process and returns every tick's record (for runs short enough to
/// hold in memory; [`simulate_into`] streams).
pub fn simulate(scenario: &Scenario, options: &SimOptions) -> Vec<TickRecord> {
    let mut records = Vec::new();
    let never: Result<(), std::convert::Infallible> = simulate_into(scenario, options, &mut |r| {
        records.push(*r);
        Ok(())
    });
    match never {
        Ok(()) => records,
    }
}

/// Runs the scenario in process under one controller and returns its metrics, accumulated
/// row by row (no log is kept: `asv tune` and `asv study` run thousands); `each` sees every
/// row as well. `None` for a run without ticks.
pub fn simulate_metrics(
    scenario: &Scenario,
    kind: ControllerKind,
    each: &mut dyn FnMut(&TickRecord),
) -> Option<asv_run_folder::metrics_json::Metrics> {
    let mut acc = crate::metrics::Accumulator::new(scenario.dt, scenario.ticks());
    let never: Result<(), std::convert::Infallible> =
        simulate_into(scenario, &SimOptions::single(kind), &mut |r| {
            acc.push(r);
            each(r);
            Ok(())
        });
    let Ok(()) = never;
    acc.finish(&scenario.name, true)
}

/// Runs the scenario in process and hands every tick's record to `sink` as it completes,
/// holding none: memory stays constant however long the run. Stops at the first error of
/// `sink`.
///
/// Per tick `k`: the plant's state at `t_k`, the reference at `t_k = k·dt`, the controller's
/// command `cmd_k`, then one RK4 step under `cmd_k`, exactly the order of SPEC §5. At a swap
/// tick the new instance takes over the old one's state ([`asv_controller::Controller::take_over`], from the hand-over state and command of `cmd_{k−1}`),
/// exactly as a standby controller process does from the hand-over state in `cmd_{k−1}`.
pub fn simulate_into<E>(
    scenario: &Scenario,
    options: &SimOptions,
    sink: &mut dyn FnMut(&TickRecord) -> Result<(), E>,
) -> Result<(), E> {
    let ticks = scenario.ticks();
    let mut plant = scenario.plant();
    let reference = scenario.reference();
    let mut controller = scenario.controller(options.controller);
    let mut label = ControllerLabel::builtin(options.controller, 1);
    let mut swaps = options.swaps.iter().peekable();
    let mut last_tau = [0.0; 3];
    for k in 0..ticks {
        let t = scenario.time_of(k);
        let state = *plant.state();
        let reference = reference.at(t);
        let input = ControlInput {
            k,
            dt: scenario.dt,
            eta: state.eta.into(),
            nu: state.nu.into(),
            eta_ref: reference.eta,
            eta_ref_dot: reference.eta_dot,
            eta_ref_ddot: reference.eta_ddot,
        };
        while let Some(swap) = swaps.next_if(|s| s.tick <= k) {
            let mut next = scenario.controller(swap.kind);
            let previous = Predecessor {
                name: controller.name(),
                handover: controller.handover(),
                tau: last_tau,
            };
            next.take_over(&previous, &input);
            controller = next;
            label = ControllerLabel::builtin(swap.kind, label.epoch + 1);
        }
        let cmd = controller.step(&input);
        sink(&TickRecord::new(
            k,
            t,
            input.eta,
            input.nu,
            reference.eta,
            cmd.tau,
            cmd.gains.as_log_order(),
            label,
        ))?;
        last_tau = cmd.tau;
        plant.step(cmd.tau);
    }
    Ok(())
}
