//! As fast as the machine allows: the lockstep loop (spin-then-block and blocking), the whole
//! `asv run --lockstep` command from spawn to exit, and the back-to-back ping-pongs, in
//! interleaved repetitions.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{anyhow, Context, Result};

use super::baselines::pingpong;
use super::{median, BenchOptions, BenchRow, Ctx};

/// The median repetition of each.
pub(super) struct BackToBack {
    pub(super) spin: BenchRow,
    pub(super) block: BenchRow,
    pub(super) iox_block: BenchRow,
    pub(super) iox_spin: BenchRow,
    pub(super) uds: BenchRow,
    /// Ticks per second of the whole command (median).
    pub(super) command_rate: f64,
    /// Every built-in spin-then-block run's ticks per second.
    pub(super) builtin_rates: Vec<f64>,
    /// Every `--controller-bin` run's ticks per second.
    pub(super) external_rates: Vec<f64>,
}

/// Runs the repetitions.
pub(super) fn measure(ctx: &Ctx<'_>) -> Result<BackToBack> {
    let opts = ctx.opts;
    let back_to_back = [
        "--round-trips".to_string(),
        opts.round_trips.to_string(),
        "--warmup".into(),
        "1000".into(),
    ];
    let scratch = scratch_dir()?;
    let mut reps: [Vec<BenchRow>; 5] = Default::default();
    let mut command_rates = Vec::new();
    let mut external_rates = Vec::new();
    let measured = (|| -> Result<()> {
        for i in 0..ctx.reps {
            for (j, no_spin) in [(0, false), (1, true)] {
                let o = ctx.run_options(opts.scenario.clone(), true, no_spin, None);
                let t = ctx.run(&o, "lockstep loop")?;
                reps[j].push(BenchRow {
                    name: String::new(),
                    latency: t.loop_latency_us,
                    rate_per_s: Some(t.ticks_per_second),
                });
            }
            command_rates.push(whole_command(opts, opts.command_ticks, &scratch, i)?);
            if let Some(ext) = ctx.external(opts.scenario.clone(), true) {
                let t = ctx.run(&ext, "lockstep loop with the controller binary")?;
                external_rates.push(t.ticks_per_second);
            }
            for (j, t) in [(2, "iox-block"), (3, "iox-spin"), (4, "uds")] {
                reps[j].push(pingpong(&opts.bin_dir, t, &back_to_back, None)?);
            }
        }
        Ok(())
    })();
    let _ = std::fs::remove_dir_all(&scratch);
    measured?;
    let builtin_rates = reps[0].iter().filter_map(|r| r.rate_per_s).collect();
    let [spin, block, iox_block, iox_spin, uds] = reps.map(median_by_rate);
    Ok(BackToBack {
        spin,
        block,
        iox_block,
        iox_spin,
        uds,
        command_rate: median(&command_rates),
        builtin_rates,
        external_rates,
    })
}

/// The run with the median rate.
fn median_by_rate(mut runs: Vec<BenchRow>) -> BenchRow {
    runs.sort_by(|a, b| {
        a.rate_per_s
            .unwrap_or(0.0)
            .total_cmp(&b.rate_per_s.unwrap_or(0.0))
    });
    let mid = runs.len() / 2;
    runs.swap_remove(mid)
}

/// Times the whole `asv run --lockstep` command for `ticks` ticks, from spawn to exit, as a
/// child process; ticks per second.
fn whole_command(opts: &BenchOptions, ticks: u64, scratch: &Path, i: usize) -> Result<f64> {
    let exe = std::env::current_exe().context("locating the asv binary")?;
    let out = scratch.join(format!("run-{i}"));
    let duration = ticks as f64 * opts.scenario.dt;
    let started = std::time::Instant::now();
    let o = Command::new(exe)
        .arg("run")
        .arg(&opts.scenario.source)
        .args(["--lockstep", "-q", "--duration", &format!("{duration}")])
        .arg("--bin-dir")
        .arg(&opts.bin_dir)
        .arg("--out")
        .arg(&out)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .output()
        .context("running asv run --lockstep")?;
    let elapsed = started.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&out);
    if !o.status.success() {
        return Err(anyhow!(
            "asv run --lockstep failed: {}",
            String::from_utf8_lossy(&o.stderr)
        ));
    }
    Ok(ticks as f64 / elapsed)
}

/// A fresh folder only this process uses, for the whole-command runs' output.
fn scratch_dir() -> Result<PathBuf> {
    use std::os::unix::fs::DirBuilderExt;
    let dir = std::env::temp_dir().join(format!(
        "asv-bench-{}-{}",
        std::process::id(),
        asv_ipc::monotonic_ns()
    ));
    // Not there before (create, not open): nobody else's folder or link is written into.
    std::fs::DirBuilder::new()
        .mode(0o700)
        .create(&dir)
        .with_context(|| format!("creating {}", dir.display()))?;
    Ok(dir)
}
