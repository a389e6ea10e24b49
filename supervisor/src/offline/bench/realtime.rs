//! The realtime loop against `cyclictest`, per scheduling policy: interleaved pairs, so that
//! both see the same host; and a user's controller binary beside the built-in PID.

use anyhow::Result;

use super::baselines::{cyclictest, fifo_permitted};
use super::{median, row, BenchRatio, BenchRow, Ctx, Findings, WAKE_FIFO_PRIORITY};

/// One policy's interleaved pairs of (realtime loop, cyclictest).
pub(super) struct WakePass {
    /// The realtime runs' timing, in order.
    runs: Vec<asv_run_folder::timing_json::Timing>,
    /// cyclictest of each pair (`None`: not installed).
    cyclictest: Vec<BenchRow>,
}

impl WakePass {
    /// Median over the pairs of ours / cyclictest's p99.9 (NaN without cyclictest).
    fn ratio(&self) -> f64 {
        let r: Vec<f64> = self
            .runs
            .iter()
            .zip(&self.cyclictest)
            .map(|(t, c)| t.wake_lateness_us.p999 / c.latency.p999)
            .collect();
        median(&r)
    }

    /// The run of median wake-up p99.9, for the rows.
    fn median_run(&self) -> &asv_run_folder::timing_json::Timing {
        let mut i: Vec<usize> = (0..self.runs.len()).collect();
        i.sort_by(|a, b| {
            self.runs[*a]
                .wake_lateness_us
                .p999
                .total_cmp(&self.runs[*b].wake_lateness_us.p999)
        });
        &self.runs[i[i.len() / 2]]
    }

    /// The median of the realtime runs' state→cmd p99.
    fn loop_p99(&self) -> f64 {
        median(
            &self
                .runs
                .iter()
                .map(|t| t.loop_latency_us.p99)
                .collect::<Vec<_>>(),
        )
    }
}

/// The realtime passes, one per policy.
pub(super) struct Realtime {
    /// `(policy, pass)`: SCHED_OTHER, then SCHED_FIFO where permitted.
    pub(super) passes: Vec<(&'static str, WakePass)>,
    /// The pass of the paced measurements' policy.
    pub(super) main: usize,
    /// The FIFO priority of the FIFO pass.
    pub(super) fifo_priority: i32,
    /// The `--controller-bin` runs under SCHED_OTHER, interleaved with the built-in's.
    pub(super) external: Vec<asv_run_folder::timing_json::Timing>,
    cyclictest_missing: bool,
}

/// Runs the passes; adds their rows and notes.
pub(super) fn measure(
    ctx: &Ctx<'_>,
    progress: &mut dyn FnMut(&str),
    out: &mut Findings,
) -> Result<Realtime> {
    let opts = ctx.opts;
    let scenario = ctx.realtime_scenario()?;
    let fifo = fifo_permitted();
    let fifo_priority = opts.rt_priority.unwrap_or(WAKE_FIFO_PRIORITY);
    let mut policies = vec![("SCHED_OTHER", None)];
    if fifo {
        policies.push(("SCHED_FIFO", Some(fifo_priority)));
    } else {
        out.notes.push(
            "SCHED_FIFO is not permitted (needs root or CAP_SYS_NICE): no SCHED_FIFO wake-up comparison"
                .into(),
        );
    }
    let mut rt = Realtime {
        passes: Vec::new(),
        main: usize::from(opts.rt_priority.is_some() && fifo),
        fifo_priority,
        external: Vec::new(),
        cyclictest_missing: false,
    };
    let mut misses = 0;
    for (policy, prio) in policies {
        progress(&format!(
            "realtime loop and cyclictest under {policy}, {} interleaved pairs",
            ctx.reps
        ));
        let mut pass = WakePass {
            runs: Vec::new(),
            cyclictest: Vec::new(),
        };
        for _ in 0..ctx.reps {
            let t = ctx.run(
                &ctx.run_options(scenario.clone(), false, false, prio),
                "realtime loop",
            )?;
            misses += t.deadline_misses;
            pass.runs.push(t);
            match cyclictest(ctx.period_us, ctx.paced_n, prio)? {
                Some(c) => pass.cyclictest.push(c),
                None => rt.cyclictest_missing = true,
            }
            if let (None, Some(ext)) = (prio, ctx.external(scenario.clone(), false)) {
                rt.external
                    .push(ctx.run(&ext, "realtime loop with the controller binary")?);
            }
        }
        rt.passes.push((policy, pass));
    }
    if misses > 0 {
        out.notes.push(format!(
            "realtime loops: {misses} deadline misses in {} runs",
            ctx.reps * rt.passes.len()
        ));
    }
    for (policy, pass) in &rt.passes {
        let t = pass.median_run();
        let tag = tag(policy);
        out.rows.push(BenchRow {
            name: format!("loop realtime{tag}: wake-up lateness"),
            latency: t.wake_lateness_us,
            rate_per_s: None,
        });
        out.rows.push(BenchRow {
            name: format!("loop realtime{tag}: state→cmd"),
            latency: t.loop_latency_us,
            rate_per_s: Some(t.ticks_per_second),
        });
    }
    Ok(rt)
}

/// A row name's policy, for the policies after the first.
fn tag(policy: &str) -> String {
    match policy {
        "SCHED_OTHER" => String::new(),
        p => format!(" ({p})"),
    }
}

impl Realtime {
    /// The median state→cmd p99 of the main pass.
    pub(super) fn loop_p99(&self) -> f64 {
        self.passes[self.main].1.loop_p99()
    }

    /// The main pass's median run's involuntary context switches.
    pub(super) fn switches(&self) -> asv_run_folder::timing_json::ContextSwitches {
        self.passes[self.main]
            .1
            .median_run()
            .host
            .involuntary_context_switches
    }

    /// The built-in PID's SCHED_OTHER runs.
    pub(super) fn builtin_runs(&self) -> &[asv_run_folder::timing_json::Timing] {
        &self.passes[0].1.runs
    }

    /// cyclictest's rows (the median pair's), or the note that it is missing.
    pub(super) fn cyclictest_rows(&self, ctx: &Ctx<'_>, out: &mut Findings) {
        if self.cyclictest_missing {
            out.notes.push(
                "cyclictest is not installed (Debian package rt-tests): no timer baseline".into(),
            );
        }
        for (policy, pass) in &self.passes {
            if let Some(c) = pass.cyclictest.get(pass.cyclictest.len() / 2) {
                out.rows.push(row(
                    &format!(
                        "cyclictest -i {}{}: wake-up latency",
                        ctx.period_us,
                        tag(policy)
                    ),
                    c.clone(),
                ));
            }
        }
    }

    /// Each policy's wake-up against cyclictest's.
    pub(super) fn wake_ratios(&self, ctx: &Ctx<'_>) -> Vec<BenchRatio> {
        self.passes
            .iter()
            .filter(|(_, pass)| !pass.cyclictest.is_empty())
            .map(|(policy, pass)| BenchRatio {
                name: format!(
                    "loop wake-up lateness p99.9 / cyclictest p99.9, {policy}, median of {} pairs",
                    ctx.reps
                ),
                ratio: pass.ratio(),
                goal: "≤ 1.25".into(),
                met: pass.ratio() <= 1.25,
            })
            .collect()
    }
}
