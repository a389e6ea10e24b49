//! `asv run`: the loop as three processes over iceoryx2, supervised.

use anyhow::Result;
use asv::live::run::{run_into, CpuPins, RowSink, RunOptions, RunReport, Tuning};
use asv::metrics;
use asv::output::{BadInput, Interrupted, OutPlan, RunOutput};
use asv::table::timing_table;
use asv_run_folder::record::TickRecord;

use super::{bin_dir_or_default, draw_run_plots, open_output, push_row, Described, ScenarioArgs};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Lockstep: no sleeping, as fast as the machine allows (default: realtime).
    // Before the shared arguments, so that the help lists it first.
    #[arg(long)]
    lockstep: bool,
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// SCHED_FIFO priority (1–99) and mlockall for the loop processes, where permitted.
    #[arg(long, value_parser = clap::value_parser!(i32).range(1..=99))]
    rt_priority: Option<i32>,
    /// Never busy-poll: every wait blocks on its event (a baseline for benchmarks).
    #[arg(long)]
    no_spin: bool,
    /// Pin processes to CPUs, e.g. `plant=0,controller=1` (roles: plant, controller,
    /// reference, supervisor; a restarted or swapped-in controller gets the controller's).
    #[arg(long, value_name = "ROLE=CPU,...")]
    cpu: Option<String>,
    /// Realtime: how the controller waits for each state — `block` on the state's event
    /// (the default), `poll` from an early wake-up that follows the timer's lateness, or
    /// `hybrid` (docs/realtime.md compares them).
    #[arg(long, value_enum, value_name = "HOW")]
    controller_wait: Option<asv_node::controller::StateWait>,
    /// Start the run with this controller binary: your own over asv-node
    /// (docs/controller-protocol.md), or a build of asv-controller (then give --controller).
    #[arg(long, value_name = "PATH")]
    controller_bin: Option<std::path::PathBuf>,
    /// Make the run reachable over Zenoh for a controller on another host:
    /// `listen=tcp/ADDR:PORT` (docs/remote.md). Off loopback it needs credentials.
    #[arg(long, value_name = "listen=tcp/ADDR:PORT")]
    remote: Option<String>,
    /// With --remote: the credentials file (`user:password` lines, 0600, yours); default:
    /// the scenario's `[remote] credentials`.
    #[arg(long, value_name = "FILE", requires = "remote")]
    credentials: Option<std::path::PathBuf>,
    /// With --remote: the first controller is the first one that joins from another host
    /// (`asv join`); tick 0 waits for it, at most 25 s. The local fallback
    /// (`[remote] fallback`) shadows it from tick 0.
    #[arg(long, requires = "remote", conflicts_with = "controller_bin")]
    wait_for_join: bool,
    /// Folder of asv-plant, asv-controller and asv-reference (default: beside asv).
    #[arg(long, hide = true)]
    bin_dir: Option<std::path::PathBuf>,
    /// Also draw the plots (SVG and PNG) into DIR/plots.
    #[arg(long)]
    plots: bool,
    /// Do not print the tables or show progress.
    #[arg(long, short)]
    quiet: bool,
}

/// `--cpu`, checked against the CPUs this process may run on (none: no pins).
pub(super) fn cpu_pins(text: Option<&str>) -> Result<CpuPins> {
    let Some(text) = text else {
        return Ok(CpuPins::default());
    };
    let allowed = asv_node::process::allowed_cpus()
        .map_err(|e| BadInput(format!("--cpu: cannot read the CPUs allowed: {e}")))?;
    Ok(CpuPins::parse(text, &allowed).map_err(|e| BadInput(format!("--cpu: {e}")))?)
}

/// What a run stopped by a signal before its first tick says (it leaves no folder).
fn interrupted_before_tick_0() -> anyhow::Error {
    let why = asv::live::run::interrupted();
    Interrupted(format!("{why} before tick 0; nothing written")).into()
}

/// After a signal, whatever else failed on the way out is part of the interruption's
/// message: a signal is exit 129/130 every time, never 1.
fn after_signal(e: anyhow::Error, interrupted: bool) -> anyhow::Error {
    match interrupted && e.downcast_ref::<Interrupted>().is_none() {
        true => Interrupted(format!("{}; then: {e:#}", asv::live::run::interrupted())).into(),
        false => e,
    }
}

/// Starts and supervises the processes, then writes the run folder (partial if the run
/// failed or was interrupted).
pub fn run(args: Args) -> Result<()> {
    let cpu = cpu_pins(args.cpu.as_deref())?;
    let scenario = args.scenario.load()?;
    let controller_bin = match &args.controller_bin {
        Some(p) => Some(asv::live::swap::controller_bin(p, "--controller-bin")?),
        None => None,
    };
    // An external binary names its own law; a kind is passed to it only when asked for.
    let kind = match controller_bin {
        Some(_) => args.scenario.controller,
        None => Some(args.scenario.kind(&scenario)),
    };
    let bin_dir = bin_dir_or_default(args.bin_dir)?;
    let remote = match &args.remote {
        Some(spec) => {
            let credentials = args
                .credentials
                .clone()
                .or_else(|| scenario.remote.credentials.clone());
            let mut r = asv::live::run::remote::RemoteOptions::new(spec, credentials, &bin_dir)
                .map_err(|e| BadInput(format!("--remote: {e}")))?;
            r.first = args.wait_for_join;
            Some(r)
        }
        None => None,
    };
    let folder_name = kind
        .filter(|_| !args.wait_for_join)
        .map(|k| k.name().to_string())
        .or_else(|| {
            controller_bin
                .as_ref()
                .and_then(|b| b.file_name())
                .map(|n| n.to_string_lossy().into_owned())
        })
        .unwrap_or_else(|| match args.wait_for_join {
            true => "remote".into(),
            false => "external".into(),
        });
    let mode = match args.lockstep {
        true => "lockstep",
        false => "realtime",
    };
    let plan = args.scenario.out_plan(&scenario, &folder_name, mode)?;
    // The shared memory of runs killed whole before this one (asv clean does the same).
    asv::live::registry::sweep_dead_runs();
    let opts = RunOptions {
        scenario,
        controller: kind,
        controller_bin,
        lockstep: args.lockstep,
        rt_priority: args.rt_priority,
        bin_dir,
        progress: !args.quiet,
        no_spin: args.no_spin,
        tuning: Tuning {
            cpu,
            controller_wait: args.controller_wait,
        },
        remote,
        out_dir: Default::default(),
    };
    let described = Described {
        command: "run",
        scenario: &opts.scenario,
        controller: &folder_name,
        mode,
        mcap: args.scenario.mcap,
    };
    supervise(&opts, &plan, &described, args.plots, args.quiet)
}

fn supervise(
    opts: &RunOptions,
    plan: &OutPlan,
    described: &Described,
    plots: bool,
    quiet: bool,
) -> Result<()> {
    let s = &opts.scenario;
    let mut folder = Folder {
        output: None,
        plan,
        described,
        opts,
    };
    asv::live::console::begin();
    let result = run_into(opts, &mut folder);
    let interrupted = asv_ipc::termination_requested();
    // The children are gone: their last lines are read, and the logs get their names.
    if let Err(e) = asv::live::console::close_logs() {
        tracing::warn!("{e}");
    }
    let (report, output) = settled(result, folder.output, &s.name, interrupted)?;
    let Some(mut output) = output else {
        let why = report.failure.as_deref().unwrap_or("the run has no ticks");
        return Err(match interrupted {
            true => interrupted_before_tick_0(),
            false => anyhow::anyhow!("{why}; no tick ran, nothing written"),
        });
    };
    let dir = output.dir().to_path_buf();
    let complete = report.failure.is_none();
    if let Some(info) = output.info_mut() {
        info.run_id = Some(report.prefix.clone());
        if let Some(s) = &report.scheduling {
            info.scheduling = s.clone();
        }
    }
    let m = output
        .finish(&s.name, complete, Some(&report.timing))
        .map_err(|e| after_signal(e, interrupted))?;
    match quiet {
        true => outln!("{}", dir.display()),
        false => {
            if let Some(m) = &m {
                out!("{}", metrics::table(m));
            }
            out!("{}", timing_table(&report.timing));
            outln!("wrote {} (run {})", dir.display(), report.prefix);
        }
    }
    if plots {
        draw_run_plots(&dir, quiet).map_err(|e| after_signal(e, interrupted))?;
    }
    match report.failure {
        None => Ok(()),
        Some(f) => {
            let msg = format!(
                "{f}; partial log of {} ticks in {}",
                report.ticks,
                dir.display()
            );
            Err(match interrupted {
                true => Interrupted(msg).into(),
                false => anyhow::anyhow!(msg),
            })
        }
    }
}

/// The run's folder, made when the run reaches tick 0, so that `asv status` shows it from
/// then on (it waited for the first row, 10 s later), and its rows.
struct Folder<'a> {
    output: Option<RunOutput>,
    plan: &'a OutPlan,
    described: &'a Described<'a>,
    opts: &'a RunOptions,
}

impl RowSink for Folder<'_> {
    fn started(&mut self) -> Result<()> {
        let o = open_output(&mut self.output, self.plan, self.described)?;
        // For asv status: where this run writes (an atomic load).
        self.opts.out_dir.get_or_init(|| o.dir().to_path_buf());
        Ok(asv::live::console::open_logs(o.dir())?)
    }

    fn row(&mut self, r: &TickRecord) -> Result<()> {
        push_row(&mut self.output, self.plan, self.described, r)
    }
}

/// The run's report and its output (if a row was written), or the error to exit with: a
/// run the signal ended keeps what it recorded, under its final names, and says where.
fn settled(
    result: Result<RunReport>,
    output: Option<RunOutput>,
    name: &str,
    interrupted: bool,
) -> Result<(RunReport, Option<RunOutput>)> {
    match (result, output) {
        (Ok(r), o) => Ok((r, o)),
        (Err(e), None) if interrupted => {
            tracing::debug!("run ended by the signal: {e:#}");
            Err(interrupted_before_tick_0())
        }
        (Err(e), Some(o)) if interrupted => {
            // Keep what was recorded: the partial log under its final names.
            let dir = o.dir().to_path_buf();
            let _ = o.finish(name, false, None);
            let e = after_signal(e, true);
            Err(e.context(format!("partial log in {}", dir.display())))
        }
        (Err(e), _) => Err(e),
    }
}
