//! `asv-fl-controller`: the feedback-linearising law as a complete, swappable, restartable
//! controller process. Everything but the law and its table is `asv_node::run_controller`.

use asv_fl_controller::{FeedbackLinearization, Table, NAME};
use asv_node::scenario::ScenarioError;

fn main() -> std::process::ExitCode {
    asv_node::run_controller(|scenario| {
        let pid = &scenario.controller.pid;
        let table: Table = scenario.external(NAME)?;
        let settings = table
            .validate(pid.bumpless_time_constant)
            .map_err(|e| ScenarioError {
                file: scenario.source.clone(),
                key: e.key,
                reason: e.reason,
            })?;
        Ok(FeedbackLinearization::new(
            scenario.model().clone(),
            pid.tau_max,
            settings,
        ))
    })
}
