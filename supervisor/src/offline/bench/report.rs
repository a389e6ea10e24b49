//! What `asv bench` reports (`--json` writes it, `asv report` reads it back) and its table.

use serde::{Deserialize, Serialize};

use asv_run_folder::timing_json::LatencyStats;

/// One controller in the loop, realtime under SCHED_OTHER (median of the runs) and lockstep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerRow {
    /// The controller: `pid (built in)` or the binary's file name.
    pub controller: String,
    /// Realtime state→cmd of the run with the median p99, µs.
    pub state_to_command: LatencyStats,
    /// Its share of that: the controller's compute, µs.
    pub compute: LatencyStats,
    /// Deadline misses over all its realtime runs.
    pub deadline_misses: u64,
    /// Realtime ticks over all its runs.
    pub ticks: u64,
    /// The controller process's CPU use in the realtime runs, % of a core (median).
    pub controller_cpu_percent: f64,
    /// Lockstep ticks per second (median run).
    pub lockstep_ticks_per_s: f64,
}

/// One measured row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchRow {
    /// What was measured.
    pub name: String,
    /// Latency percentiles in µs.
    #[serde(flatten)]
    pub latency: LatencyStats,
    /// Operations per second (ticks or round trips), where meaningful.
    pub rate_per_s: Option<f64>,
}

/// A ratio of ours to a baseline, with the goal it is judged against.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchRatio {
    /// What is compared.
    pub name: String,
    /// Ours divided by the baseline; NaN (JSON `null`) when the baseline measured zero.
    #[serde(deserialize_with = "nan_from_null")]
    pub ratio: f64,
    /// The goal, in words.
    pub goal: String,
    /// Whether the goal was met.
    pub met: bool,
}

/// The whole report (`--json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    /// CPU model, cores and kernel.
    pub machine: String,
    /// Scheduling policy of everything measured.
    pub policy: String,
    /// Tick period, µs.
    pub period_us: f64,
    /// Rows.
    pub rows: Vec<BenchRow>,
    /// Ratios against the baselines.
    pub ratios: Vec<BenchRatio>,
    /// Things the user should know (cyclictest missing, RT not permitted, …).
    pub notes: Vec<String>,
    /// The built-in PID and `--controller-bin` side by side (empty without it).
    #[serde(default)]
    pub controllers: Vec<ControllerRow>,
    /// CPU time the hypervisor stole over the whole bench, % (`/proc/stat`), and the
    /// realtime loop's involuntary context switches per process: a bad tail with these high
    /// was the host's, not the loop's (absent from older reports: zeros).
    #[serde(default)]
    pub host: asv_run_folder::timing_json::HostNoise,
}

/// serde_json writes a NaN as `null`; this reads it back as NaN, so a report round-trips.
fn nan_from_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Option::<f64>::deserialize(d).map(|v| v.unwrap_or(f64::NAN))
}

/// The report as a table.
pub fn table(r: &BenchReport) -> String {
    let c = &r.host.involuntary_context_switches;
    let mut s = format!(
        "{}\npolicy: {}, period {} µs\nhost: steal {:.1} % of CPU time over the bench; realtime loop involuntary context switches: plant {}, controller {}, reference {}, supervisor {}\n\n",
        r.machine, r.policy, r.period_us, r.host.steal_percent, c.plant, c.controller, c.reference, c.supervisor
    );
    s.push_str(&format!(
        "{:<58}{:>8}{:>9}{:>9}{:>9}{:>9}{:>9}{:>11}\n",
        "[µs]", "samples", "p50", "p90", "p99", "p99.9", "max", "rate/s"
    ));
    for row in &r.rows {
        let l = &row.latency;
        let rate = row.rate_per_s.map_or(String::new(), |v| format!("{v:.0}"));
        s.push_str(&format!(
            "{:<58}{:>8}{:>9.1}{:>9.1}{:>9.1}{:>9.1}{:>9.1}{:>11}\n",
            row.name, l.samples, l.p50, l.p90, l.p99, l.p999, l.max, rate
        ));
    }
    s.push('\n');
    for x in &r.ratios {
        s.push_str(&format!(
            "{:<84}{:>8.3}  goal {} {}\n",
            x.name,
            x.ratio,
            x.goal,
            if x.met { "(met)" } else { "(NOT met)" }
        ));
    }
    if !r.controllers.is_empty() {
        s.push_str(&format!(
            "\n{:<30}{:>9}{:>9}{:>9}{:>12}{:>9}{:>14}{:>12}{:>12}\n",
            "controller [µs]",
            "p50",
            "p99",
            "p99.9",
            "compute p50",
            "misses",
            "ticks",
            "CPU %",
            "lockstep/s"
        ));
        for c in &r.controllers {
            let l = &c.state_to_command;
            s.push_str(&format!(
                "{:<30}{:>9.1}{:>9.1}{:>9.1}{:>12.1}{:>9}{:>14}{:>12.1}{:>12.0}\n",
                c.controller,
                l.p50,
                l.p99,
                l.p999,
                c.compute.p50,
                c.deadline_misses,
                c.ticks,
                c.controller_cpu_percent,
                c.lockstep_ticks_per_s
            ));
        }
    }
    for n in &r.notes {
        s.push_str(&format!("note: {n}\n"));
    }
    s
}
