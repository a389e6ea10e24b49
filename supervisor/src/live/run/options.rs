//! What a multi-process run is asked to do ([`RunOptions`]) and what it produced
//! ([`RunReport`]).

use std::path::PathBuf;

use asv_controller::ControllerKind;
use asv_node::scenario::Scenario;

use super::pins::Tuning;
use super::remote;
use asv_run_folder::timing_json::Timing;

/// Options of a multi-process run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The validated scenario.
    pub scenario: Scenario,
    /// Built-in law of epoch 1 (`--kind` for its binary); `None` with an external
    /// `controller_bin`, which names its own law.
    pub controller: Option<ControllerKind>,
    /// Another controller binary for epoch 1 and its replacements (`asv run
    /// --controller-bin`), speaking the protocol in `docs/controller-protocol.md`.
    pub controller_bin: Option<PathBuf>,
    /// Lockstep (as fast as possible) instead of realtime.
    pub lockstep: bool,
    /// SCHED_FIFO priority for the loop processes, where permitted.
    pub rt_priority: Option<i32>,
    /// Where `asv-plant`, `asv-controller` and `asv-reference` are.
    pub bin_dir: PathBuf,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// Never busy-poll (the blocking baseline).
    pub no_spin: bool,
    /// CPU pins and the controller's wait (`--cpu`, `--controller-wait`).
    pub tuning: Tuning,
    /// `--remote`: the run's services over Zenoh, for a controller on another host.
    pub remote: Option<remote::RemoteOptions>,
    /// The run's output folder once the sink has created it, for `asv status` (never set
    /// where rows are not written, e.g. by `asv bench`).
    pub out_dir: std::sync::Arc<std::sync::OnceLock<PathBuf>>,
}

/// What a run produced; `failure` is set (and the log partial) when it did not complete.
#[derive(Debug)]
pub struct RunReport {
    /// The run's iceoryx2 prefix (its id).
    pub prefix: String,
    /// Rows handed to the sink: one per complete tick, in order.
    pub ticks: u64,
    /// Timing and incident counts.
    pub timing: Timing,
    /// Why the run ended early, if it did.
    pub failure: Option<String>,
    /// The plant's scheduling policy, as seen while it ran (the loop's; `None` if it was
    /// never sampled).
    pub scheduling: Option<asv_run_folder::run_json::Scheduling>,
}
