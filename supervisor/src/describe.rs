//! What this process writes into a folder's `run.json` about itself and its scenario: the
//! command line, the build, the machine and the scheduling ([`run_info`]), and the scenario
//! run ([`scenario_ref`]). The format is `asv_run_folder::run_json`'s; the probing is here.

use std::path::Path;

use asv_node::scenario::Scenario;
use asv_run_folder::run_json::{
    PlannedSwap, RunInfo, ScenarioRef, Stamp, RUN_JSON_FORMAT, SCENARIO_COPY,
};

use crate::host::{scheduling_of, this_machine};

/// The description of a folder written by `command`, started at `stamp`, with this process's
/// command line, build, machine and scheduling; the caller fills in the rest.
pub fn run_info(command: &str, stamp: Stamp, folder: &Path) -> RunInfo {
    RunInfo {
        format: RUN_JSON_FORMAT,
        command: command.to_string(),
        command_line: std::env::args_os()
            .map(|a| a.to_string_lossy().into_owned())
            .collect(),
        asv_version: env!("CARGO_PKG_VERSION").to_string(),
        git_commit: option_env!("ASV_GIT_COMMIT")
            .filter(|c| !c.is_empty())
            .map(str::to_string),
        started_utc: stamp.rfc3339(),
        folder: folder
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        run_id: None,
        scenario: None,
        controller: None,
        mode: None,
        host: this_machine(),
        scheduling: scheduling_of(0).unwrap_or_default(),
        controller_timeline: Vec::new(),
    }
}

/// The reference to `scenario`, whose copy is [`SCENARIO_COPY`].
pub fn scenario_ref(scenario: &Scenario) -> ScenarioRef {
    ScenarioRef {
        name: scenario.name.clone(),
        source: scenario.source.display().to_string(),
        copy: SCENARIO_COPY.into(),
        dt: scenario.dt,
        duration_s: scenario.duration,
        scheduled_swaps: scenario
            .swaps
            .iter()
            .map(|w| PlannedSwap {
                tick: w.tick,
                controller: w.kind.name().to_string(),
            })
            .collect(),
    }
}
