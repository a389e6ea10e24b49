//! `asv-fl-controller`: the feedback-linearising law as a complete, swappable, restartable
//! controller process. Everything but the law and its table is `asv_node::run_controller`.

use std::io::Read;

use anyhow::Result;
use asv_fl_controller::{FeedbackLinearization, Table, TABLE};
use asv_node::scenario::{Scenario, ScenarioError, MAX_FILE_BYTES};

fn main() -> std::process::ExitCode {
    asv_node::run_controller(|scenario| {
        let pid = &scenario.controller.pid;
        let settings = table(scenario)?
            .validate(pid.bumpless_time_constant)
            .map_err(|e| refusal(scenario, e.key, e.reason))?;
        Ok(FeedbackLinearization::new(
            scenario.model().clone(),
            pid.tau_max,
            settings,
        ))
    })
}

fn refusal(scenario: &Scenario, key: String, reason: String) -> ScenarioError {
    ScenarioError {
        file: scenario.source.clone(),
        key,
        reason,
    }
}

/// The law's table, read from the scenario file. Interim, until the scenario loader hands
/// out `[external.*]` tables itself (`Scenario::external`).
fn table(scenario: &Scenario) -> Result<Table> {
    let mut text = String::new();
    std::fs::File::open(&scenario.source)?
        .take(MAX_FILE_BYTES)
        .read_to_string(&mut text)?;
    let root: toml::Table = text.parse()?;
    let value = root
        .get("external")
        .and_then(|e| e.get(&TABLE["external.".len()..]))
        .ok_or_else(|| refusal(scenario, TABLE.into(), "missing table".into()))?;
    Ok(value
        .clone()
        .try_into()
        .map_err(|e: toml::de::Error| refusal(scenario, TABLE.into(), e.message().into()))?)
}
