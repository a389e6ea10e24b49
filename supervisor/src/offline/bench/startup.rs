//! Start-up: the time from `asv run` to tick 0 of short lockstep runs, against its goal.

use anyhow::{anyhow, Result};

use super::{median, BenchRatio, Ctx, Findings, STARTUP_GOAL_MS};

/// Runs whose start-up is measured (the goal is a median of 20).
const STARTUP_RUNS: usize = 20;
/// Each of them is this long (10 ticks at 10 ms): start-up, not the loop, is measured.
const STARTUP_RUN_S: f64 = 0.1;

/// Runs them; adds the phases' medians as a note and the goal's ratio.
pub(super) fn measure(
    ctx: &Ctx<'_>,
    progress: &mut dyn FnMut(&str),
    out: &mut Findings,
) -> Result<()> {
    progress(&format!(
        "start-up to tick 0, {STARTUP_RUNS} short lockstep runs"
    ));
    let short = ctx
        .opts
        .scenario
        .clone()
        .with_duration(STARTUP_RUN_S)
        .map_err(|e| anyhow!("{e}"))?;
    let mut startups = Vec::with_capacity(STARTUP_RUNS);
    for _ in 0..STARTUP_RUNS {
        let t = ctx.run(
            &ctx.run_options(short.clone(), true, false, None),
            "start-up run",
        )?;
        startups.push(t.startup_ms);
    }
    let phase = |f: fn(&asv_run_folder::timing_json::StartupMs) -> f64| {
        median(&startups.iter().map(f).collect::<Vec<_>>())
    };
    out.notes.push(format!(
        "start-up to tick 0, medians of {STARTUP_RUNS} runs [ms]: spawn {:.1}, node creation {:.1}, connection {:.1}, handshake {:.1}, total {:.1} (timed inside the supervisor, from the start of the run)",
        phase(|p| p.spawn),
        phase(|p| p.node_creation),
        phase(|p| p.connection),
        phase(|p| p.handshake),
        phase(|p| p.total),
    ));
    out.ratios.extend(startup_ratio(
        &startups.iter().map(|p| p.total).collect::<Vec<_>>(),
    ));
    Ok(())
}

/// The start-up goal from the time to tick 0 of repeated runs (`timing.json`
/// `startup_ms.total`, ms): their median against [`STARTUP_GOAL_MS`]; `None` without runs.
pub fn startup_ratio(totals_ms: &[f64]) -> Option<BenchRatio> {
    if totals_ms.is_empty() {
        return None;
    }
    let m = median(totals_ms);
    Some(BenchRatio {
        name: format!(
            "start-up to tick 0, median of {} runs, ms / {STARTUP_GOAL_MS}",
            totals_ms.len()
        ),
        ratio: m / STARTUP_GOAL_MS,
        goal: "≤ 1".into(),
        met: m <= STARTUP_GOAL_MS,
    })
}
