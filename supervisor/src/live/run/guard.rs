//! The run's processes and iceoryx2 files, stopped and removed whatever path the supervisor
//! leaves by.

use std::path::PathBuf;
use std::time::Duration;

use asv_ipc::monotonic_ns;

use crate::live::children;
use crate::live::children::{Child, Role};
use asv_run_folder::timing_json::{ContextSwitches, CpuPercent, Memory, PerProcess};

/// How long a child left running when the supervisor leaves has to exit after SIGTERM before
/// SIGKILL: the run is over by then, so only long enough to let it leave cleanly.
const LEAVING_GRACE: Duration = Duration::from_millis(200);

/// How long the bridge has to leave after the stop before SIGTERM (it writes its counters,
/// `timing.json`'s `remote`, after closing its session).
const BRIDGE_GRACE: Duration = Duration::from_secs(5);

/// The run's processes and iceoryx2 files; dropping it stops every child and removes the
/// files, whatever path the supervisor leaves by.
pub(super) struct RunGuard {
    pub(super) prefix: String,
    pub(super) children: Vec<Child>,
    pub(super) registry: Option<PathBuf>,
    /// When the run began (before its first process), CLOCK_MONOTONIC ns, and the
    /// supervisor's CPU time then: the span CPU use is a share of.
    started_ns: u64,
    own_cpu_at_start_ns: u64,
    /// The CPUs the supervisor ran on before it pinned itself, to return to when the run
    /// ends (`asv bench` runs more after it).
    pub(super) unpin_to: Option<Vec<usize>>,
}

impl RunGuard {
    pub(super) fn new(prefix: &str) -> Self {
        Self {
            prefix: prefix.to_string(),
            children: Vec::new(),
            registry: None,
            started_ns: monotonic_ns(),
            own_cpu_at_start_ns: crate::host::own_cpu_ns(),
            unpin_to: None,
        }
    }

    pub(super) fn stop_all(&mut self, grace: Duration) {
        for c in &mut self.children {
            c.sample_memory();
        }
        for c in &mut self.children {
            // The bridge closes its Zenoh session and then writes its counters: on a loaded
            // host that takes longer than a loop process's exit.
            let grace = match c.role {
                Role::Bridge => grace.max(BRIDGE_GRACE),
                _ => grace,
            };
            c.stop(grace);
        }
    }

    /// The plant's scheduling policy, as last sampled.
    pub(super) fn plant_scheduling(&self) -> Option<asv_run_folder::run_json::Scheduling> {
        self.children
            .iter()
            .find(|c| c.role == Role::Plant)
            .and_then(|c| c.scheduling.clone())
    }

    /// Involuntary context switches per role (controller instances together), and the
    /// supervisor's own.
    pub(super) fn involuntary_switches(&self) -> ContextSwitches {
        let own = crate::host::own_involuntary_switches();
        self.per_role(own, |c| c.involuntary_switches, |a, b| a + b)
    }

    /// Peak memory per role, and the supervisor's own.
    pub(super) fn peak_memory(&self) -> Memory {
        let own = children::peak_rss_kib(std::process::id() as i32).unwrap_or(0);
        self.per_role(own, |c| c.max_rss_kib, u64::max)
    }

    /// CPU time per role from the run's start until now, % of one core (controller
    /// instances together), and the supervisor's own.
    pub(super) fn cpu_percent(&self) -> CpuPercent {
        let own = crate::host::own_cpu_ns().saturating_sub(self.own_cpu_at_start_ns);
        let wall = monotonic_ns().saturating_sub(self.started_ns).max(1);
        self.per_role(own, |c| c.cpu_ns, |a, b| a + b)
            .map(|ns| 100.0 * ns as f64 / wall as f64)
    }

    /// `value` of every child, combined per role (several controller instances), beside the
    /// supervisor's `own`.
    fn per_role(
        &self,
        own: u64,
        value: impl Fn(&Child) -> u64,
        combine: impl Fn(u64, u64) -> u64,
    ) -> PerProcess {
        let mut p = PerProcess {
            supervisor: own,
            ..PerProcess::default()
        };
        for c in &self.children {
            let slot = match c.role {
                Role::Plant => &mut p.plant,
                Role::Controller => &mut p.controller,
                Role::Reference => &mut p.reference,
                // Not a loop process: its cost is the link's, reported with it.
                Role::Bridge => continue,
            };
            *slot = combine(*slot, value(c));
        }
        p
    }
}

impl Drop for RunGuard {
    fn drop(&mut self) {
        self.stop_all(LEAVING_GRACE);
        if let Some(r) = &self.registry {
            let _ = std::fs::remove_file(r);
        }
        if let Some(cpus) = self.unpin_to.take() {
            if let Err(e) = asv_node::process::pin_to_cpus(&cpus) {
                tracing::warn!("could not return the supervisor to CPUs {cpus:?}: {e}");
            }
        }
        if let Err(e) = asv_ipc::cleanup_dead_nodes(&self.prefix) {
            tracing::debug!("dead-node cleanup: {e}");
        }
        match asv_ipc::remove_prefix_files(&self.prefix) {
            Ok(n) => tracing::debug!(prefix = %self.prefix, files = n, "removed the run's files"),
            Err(e) => {
                tracing::warn!(prefix = %self.prefix, "could not remove the run's files: {e}")
            }
        }
    }
}
