//! `asv bench`: the loop's latency and jitter against baselines.

use std::path::PathBuf;

use anyhow::Result;
use asv::output::{self, BadInput};

use super::{bin_dir_or_default, load_scenario};

/// Fewest round trips of a back-to-back ping-pong, whatever --round-trips says.
const MIN_ROUND_TRIPS: u64 = 100;
/// Fewest ticks of a whole-command lockstep run, whatever --command-ticks says.
const MIN_COMMAND_TICKS: u64 = 100;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario whose loop is measured (default: the shipped config/circular.toml, found
    /// beside the asv binary, in <prefix>/share/asv/, or compiled in).
    #[arg(value_parser = asv::shipped::scenario_path)]
    scenario: Option<PathBuf>,
    /// Seconds of each realtime loop (and of each paced baseline and of each cyclictest).
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// SCHED_FIFO priority for everything measured, where permitted.
    #[arg(long, value_parser = clap::value_parser!(i32).range(1..=99))]
    rt_priority: Option<i32>,
    /// Round trips of each back-to-back ping-pong.
    #[arg(long, default_value_t = 20_000)]
    round_trips: u64,
    /// Repetitions of every measurement but the paced ping-pongs, interleaved (medians
    /// reported): realtime loop and cyclictest pairs per policy, lockstep runs, whole
    /// lockstep commands and back-to-back ping-pongs.
    #[arg(long, default_value_t = 3)]
    repetitions: usize,
    /// Ticks of each whole `asv run --lockstep` command timed from spawn to exit.
    #[arg(long, default_value_t = asv::offline::bench::COMMAND_TICKS)]
    command_ticks: u64,
    /// Pin the loop's processes to CPUs, as `asv run --cpu` (e.g. `plant=0,controller=1`).
    #[arg(long, value_name = "ROLE=CPU,...")]
    cpu: Option<String>,
    /// How the realtime controller waits for each state, as `asv run --controller-wait`.
    #[arg(long, value_enum, value_name = "HOW")]
    controller_wait: Option<asv_node::controller::StateWait>,
    /// Also measure the loop with this controller binary beside the built-in PID (realtime
    /// under SCHED_OTHER, interleaved, and lockstep), e.g. examples/python/pid_controller.py.
    #[arg(long, value_name = "PATH")]
    controller_bin: Option<PathBuf>,
    /// Also measure the loop with its controller ashore (asv join over Zenoh on loopback,
    /// realtime and lockstep) beside Zenoh ping-pongs with the loop's payloads, paced and
    /// back to back (needs asv-bridge: docs/remote.md).
    #[arg(long)]
    remote: bool,
    /// Also write the report as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Folder of the asv binaries (default: beside asv).
    #[arg(long, hide = true)]
    bin_dir: Option<PathBuf>,
}

/// Measures, prints the table, and writes the JSON and the percentile plot.
pub fn run(args: Args) -> Result<()> {
    // Kept until the end: a compiled-in default is a temporary file the processes read.
    let (path, _shipped) = match &args.scenario {
        Some(p) => (p.clone(), None),
        None => {
            let s = asv::shipped::default_scenario()?;
            (s.path.clone(), Some(s))
        }
    };
    let scenario = load_scenario(&path, None, &[])?;
    let bin_dir = bin_dir_or_default(args.bin_dir)?;
    let duration = args.duration;
    if !(duration.is_finite() && duration >= 1.0) {
        return Err(BadInput(format!("--duration: must be at least 1 s, got {duration}")).into());
    }
    // The run limits (ticks per run, scheduled swaps inside the run) hold here too.
    scenario
        .clone()
        .with_duration(duration)
        .map_err(BadInput::from)?;
    let controller_bin = match &args.controller_bin {
        Some(p) => Some(asv::live::swap::controller_bin(p, "--controller-bin")?),
        None => None,
    };
    let command_ticks = args.command_ticks.max(MIN_COMMAND_TICKS);
    scenario
        .clone()
        .with_duration(command_ticks as f64 * scenario.dt)
        .map_err(|e| BadInput(format!("--command-ticks: {e}")))?;
    let opts = asv::offline::bench::BenchOptions {
        scenario,
        duration,
        rt_priority: args.rt_priority,
        bin_dir,
        round_trips: args.round_trips.max(MIN_ROUND_TRIPS),
        repetitions: args.repetitions,
        command_ticks,
        controller_bin,
        remote: args.remote,
        tuning: asv::live::run::Tuning {
            cpu: super::run::cpu_pins(args.cpu.as_deref())?,
            controller_wait: args.controller_wait,
        },
    };
    let report = asv::offline::bench::bench(&opts, |stage| eprintln!("asv bench: {stage}…"))?;
    out!("{}", asv::offline::bench::table(&report));
    if let Some(path) = &args.json {
        asv_run_folder::json::write(path, &report)?;
    }
    // The percentile plot beside the JSON (or under runs/ without --json).
    let plot_dir = match args.json.as_ref().and_then(|p| p.parent()) {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        Some(_) => PathBuf::from("."),
        None => {
            let stamp = asv_run_folder::run_json::Stamp::now();
            let dir = output::prepare_named_dir(stamp, output::Latest::Tool("bench"), &["bench"])?;
            let info = asv::describe::run_info("bench", stamp, &dir);
            output::describe_dir(&dir, &info, None)?;
            dir
        }
    };
    let files = asv::offline::report::bench_plot(&report, &plot_dir)?;
    outln!(
        "wrote {}",
        files
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}
