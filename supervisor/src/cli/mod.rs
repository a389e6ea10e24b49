//! The `asv` command line: the top-level command, what the subcommands share (scenario
//! arguments, the controller kind, plots, exit codes) and one module per subcommand.

/// `print!` to stdout that takes a closed pipe (`asv run … | head -0`) quietly: the command
/// goes on, and a run still writes its folder. (`print!` panics there: Rust ignores SIGPIPE.)
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout().lock(), $($arg)*);
    }};
}

/// [`out!`] with a newline.
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout().lock(), $($arg)*);
    }};
}

mod bench;
mod clean;
mod compare;
mod completions;
mod echo;
mod export;
mod join;
mod logs;
mod man;
mod replay;
mod report;
mod run;
mod simulate;
mod status;
mod stop;
mod study;
mod suggest;
mod swap;
mod tune;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Result;
use asv::output::{BadInput, Interrupted, OutPlan, RunOutput};
use asv_controller::{ControllerKind, UnknownController};
use asv_node::scenario::Scenario;
use asv_run_folder::record::TickRecord;
use asv_run_folder::run_json::{RunInfo, Stamp};
use clap::builder::{PossibleValue, TypedValueParser};
use clap::{Parser, Subcommand};

/// The environment `asv` reads (`--help`'s and the manual page's).
macro_rules! environment {
    () => {
        "\
Environment:
  RUST_LOG   log filter for asv and the processes it starts (default: warn), e.g.
             RUST_LOG=asv=info or RUST_LOG=asv_node=debug
  NO_COLOR   when set and not empty, no colours; there are none either when stderr is
             not a terminal"
    };
}

/// Its exit codes (likewise).
macro_rules! exit_status {
    () => {
        "\
Exit status:
  0    success
  1    the run failed (a process died beyond its restarts, a file could not be written, ...)
  2    bad input: a scenario, an argument or a folder to fix (error: file: key: reason)
  129  hung up (SIGHUP: the terminal closed): stopped as by Ctrl-C, the partial log kept
  130  interrupted by SIGINT or SIGTERM (Ctrl-C): the partial log kept"
    };
}

/// The environment, for the manual page's ENVIRONMENT.
const ENVIRONMENT: &str = environment!();
/// The exit codes, for its EXIT STATUS.
const EXIT_STATUS: &str = exit_status!();
/// What `asv --help` ends with: the environment it reads and its exit codes.
const AFTER_HELP: &str = concat!(environment!(), "\n\n", exit_status!());

/// Real-time ASV trajectory tracking: the paper's vessel, PID and Fuzzy-PID controllers.
#[derive(Debug, Parser)]
#[command(name = "asv", version, about, after_help = AFTER_HELP)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the whole loop in one process and write log.csv and metrics.json.
    Simulate(simulate::Args),
    /// Run the loop as three processes (plant, controller, reference) over iceoryx2.
    Run(run::Args),
    /// Plots of one or more run folders (several are overlaid, one colour per run).
    Report(report::Args),
    /// PID against Fuzzy-PID in process, in the form of the paper's Tables 8 and 9.
    Compare(compare::Args),
    /// Hot-swap the controller of a running `asv run` session.
    Swap(swap::Args),
    /// Run a controller on this host for a run on another, over Zenoh (docs/remote.md).
    Join(join::Args),
    /// List running `asv run` sessions and their active controllers.
    Status(status::Args),
    /// Stop a running `asv run` session as Ctrl-C at its terminal would (the partial log kept).
    Stop(stop::Args),
    /// Print a running session's samples live (state, reference, command, applied, timing).
    Echo(echo::Args),
    /// Print what a run's processes wrote to stderr, and the supervisor's log (logs/ of DIR).
    Logs(logs::Args),
    /// Remove the shared memory of runs whose processes all died (asv run and status do too).
    Clean(clean::Args),
    /// Measure the loop's latency and jitter against ping-pong and cyclictest baselines.
    Bench(bench::Args),
    /// Optimise a controller's parameters in process and write the tuned scenario.
    Tune(tune::Args),
    /// Simulate a matrix of paths, controllers, disturbances and seeds, with its statistics.
    Study(study::Args),
    /// Convert a run folder for other tools (--mcap: run.mcap for Foxglove and rerun).
    Export(export::Args),
    /// Feed a recorded run's states to a controller, open loop, beside the recorded commands.
    Replay(replay::Args),
    /// Print the shell completion script for asv (bash, zsh, fish, elvish, powershell).
    Completions(completions::Args),
    /// Print the manual page of asv, or of one of its subcommands (roff, for man).
    Man(man::Args),
}

impl Cli {
    /// The command line of this process, or its usage error printed (exit 2), with a tip for
    /// a mistyped subcommand clap finds none for ([`suggest`]).
    pub fn parse_args() -> Self {
        use clap::{CommandFactory, FromArgMatches};
        let mut cmd = Self::command();
        cmd.try_get_matches_from_mut(std::env::args_os())
            .and_then(|m| Self::from_arg_matches(&m))
            .unwrap_or_else(|e| suggest::with_suggestion(e.format(&mut cmd), &cmd).exit())
    }

    /// Runs the chosen subcommand.
    pub fn run(self) -> Result<()> {
        match self.command {
            Command::Simulate(a) => simulate::run(a),
            Command::Run(a) => run::run(a),
            Command::Report(a) => report::run(a),
            Command::Compare(a) => compare::run(a),
            Command::Swap(a) => swap::run(a),
            Command::Join(a) => join::run(a),
            Command::Status(a) => status::run(a),
            Command::Stop(a) => stop::run(a),
            Command::Echo(a) => echo::run(a),
            Command::Logs(a) => logs::run(a),
            Command::Clean(a) => clean::run(a),
            Command::Bench(a) => bench::run(a),
            Command::Tune(a) => tune::run(a),
            Command::Study(a) => study::run(a),
            Command::Replay(a) => replay::run(a),
            Command::Export(a) => export::run(a),
            Command::Completions(a) => completions::run(a),
            Command::Man(a) => man::run(a),
        }
    }
}

/// Exit code after SIGINT or SIGTERM: 128 + SIGINT, what shells report for Ctrl-C. The two
/// signals cannot be told apart (iceoryx2 keeps only "termination requested"), so SIGTERM
/// gives 130 too.
const EXIT_INTERRUPTED: u8 = 130;
/// Exit code after SIGHUP (128 + 1), which stops a run as SIGINT does.
const EXIT_HANGUP: u8 = 129;

// Exit code for input the user must fix; clap's usage errors exit with it too. One
// definition for `asv` and the loop's processes.
use asv_node::args::EXIT_BAD_INPUT;

/// Prints a subcommand's error and gives its exit code: 2 for bad input, 130 after a
/// signal, 1 for anything else.
pub fn exit_code(result: Result<()>) -> ExitCode {
    let Err(e) = result else {
        return ExitCode::SUCCESS;
    };
    if let Some(bad) = e.downcast_ref::<BadInput>() {
        errln(&format!("error: {bad}"));
        ExitCode::from(EXIT_BAD_INPUT)
    } else if e.downcast_ref::<Interrupted>().is_some() {
        errln(&format!("error: {e:#}"));
        match asv_ipc::hangup_received() {
            true => ExitCode::from(EXIT_HANGUP),
            false => ExitCode::from(EXIT_INTERRUPTED),
        }
    } else {
        errln(&format!("error: {e:#}"));
        ExitCode::from(1)
    }
}

/// One line to stderr, taking a closed pipe quietly (`eprintln!` panics there).
fn errln(line: &str) {
    use std::io::Write as _;
    let _ = writeln!(std::io::stderr().lock(), "{line}");
}

/// Logs to stderr, warnings and up unless `RUST_LOG` says otherwise.
pub fn init_tracing() {
    use tracing_subscriber::EnvFilter;
    let filter =
        EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("warn,iceoryx2=error"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        // Whole lines, above a live run's progress bar and into its logs/supervisor.log.
        .with_writer(asv::live::console::SupervisorLog::default)
        .with_ansi(asv_node::process::colour_on_stderr())
        .init();
}

/// `--out`, `--force` and `-q` of the offline tools that write what they made (replay, study,
/// tune), declared once; a tool words its own help with `mut_arg`.
#[derive(Debug, clap::Args)]
struct OutputArgs {
    /// Output folder (default: a new folder under runs/). It must be missing or empty.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Reuse a non-empty --out that holds only this command's files: they are deleted first.
    #[arg(long)]
    force: bool,
    /// Print only the output folder.
    #[arg(long, short)]
    quiet: bool,
}

/// What `asv simulate` and `asv run` both take: the scenario, the controller, the run
/// length, the output folder and scheduled swaps.
#[derive(Debug, clap::Args)]
struct ScenarioArgs {
    /// Scenario file (TOML), e.g. config/circular.toml, or a shipped scenario's name
    /// (circular, lemniscate, circular-tuned, …).
    #[arg(value_parser = asv::shipped::scenario_path)]
    scenario: PathBuf,
    /// Controller to run (default: the scenario's `controller.default`).
    #[arg(long, value_parser = KindParser)]
    controller: Option<ControllerKind>,
    /// Run length in seconds (default: the scenario's `simulation.duration`).
    #[arg(long, allow_negative_numbers = true)]
    duration: Option<f64>,
    /// Output folder (default: a new folder under runs/). It must be missing or empty.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Reuse a non-empty --out that holds only a run's files: they are deleted first.
    #[arg(long)]
    force: bool,
    /// Swap the controller at S seconds to KIND (`S=KIND`, repeatable; adds to the
    /// scenario's `[[swap]]` list).
    #[arg(long = "swap-at", value_name = "S=KIND", value_parser = swap_at)]
    swap_at: Vec<String>,
    /// Also write run.mcap (for Foxglove, rerun and the MCAP tools) beside log.csv.
    #[arg(long)]
    mcap: bool,
}

impl ScenarioArgs {
    /// The scenario with `--duration` and `--swap-at` applied; any refusal is bad input.
    fn load(&self) -> Result<Scenario> {
        load_scenario(&self.scenario, self.duration, &self.swap_at)
    }

    /// `--controller`, else the scenario's default.
    fn kind(&self, scenario: &Scenario) -> ControllerKind {
        self.controller.unwrap_or(scenario.default_controller)
    }

    /// Checks `--out`/`--force` (exit 2 if unusable); the default folder is
    /// `runs/<UTC time>_<scenario>_<controller>_<mode>`.
    fn out_plan(&self, scenario: &Scenario, controller: &str, mode: &str) -> Result<OutPlan> {
        OutPlan::check(
            self.out.clone(),
            self.force,
            asv::output::Latest::Run,
            &[&scenario.name, controller, mode],
        )
    }
}

/// `ControllerKind` as clap parses it: through its `FromStr`, so a bad name is a usage error
/// (exit 2) in the controller crate's words, with the kinds listed in the help.
#[derive(Debug, Clone, Copy)]
struct KindParser;

impl TypedValueParser for KindParser {
    type Value = ControllerKind;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &OsStr,
    ) -> Result<ControllerKind, clap::Error> {
        let from_str: fn(&str) -> Result<ControllerKind, UnknownController> = str::parse;
        from_str.parse_ref(cmd, arg, value)
    }

    fn possible_values(&self) -> Option<Box<dyn Iterator<Item = PossibleValue> + '_>> {
        let kinds = [
            (ControllerKind::Pid, "Fixed-gain PID (paper eq. 15)"),
            (
                ControllerKind::FuzzyPid,
                "PID with Mamdani gain scheduling (paper eq. 14)",
            ),
        ];
        Some(Box::new(kinds.into_iter().map(|(kind, help)| {
            PossibleValue::new(kind.name()).help(help)
        })))
    }
}

/// Checks the form of one `--swap-at S=KIND` (a positive number of seconds, a controller
/// kind) and keeps the text as typed: the scenario checks it against the run (lead time,
/// end, other swaps) and names it so in its messages.
fn swap_at(spec: &str) -> Result<String, String> {
    let (at, kind) = spec
        .split_once('=')
        .ok_or("expected SECONDS=KIND (e.g. 30=fuzzy-pid)")?;
    let at: f64 = at
        .trim()
        .parse()
        .map_err(|_| format!("expected a number of seconds before '=', got {at:?}"))?;
    if !(at.is_finite() && at > 0.0) {
        return Err(format!(
            "the time must be a positive number of seconds, got {at}"
        ));
    }
    match kind.trim() {
        "" => Err("expected pid or fuzzy-pid after '='".into()),
        kind => kind
            .parse::<ControllerKind>()
            .map(|_| spec.to_string())
            .map_err(|e| e.to_string()),
    }
}

/// Loads a scenario, applying `--duration` and `--swap-at`; any refusal is bad input (exit 2).
fn load_scenario(path: &Path, duration: Option<f64>, swaps: &[String]) -> Result<Scenario> {
    with_overrides(
        Scenario::load(path).map_err(BadInput::from)?,
        duration,
        swaps,
    )
}

/// Applies `--duration`, then `--swap-at` (checked against the run as shortened or
/// lengthened); any refusal is bad input (exit 2).
fn with_overrides(mut s: Scenario, duration: Option<f64>, swaps: &[String]) -> Result<Scenario> {
    if let Some(d) = duration {
        s = s.with_duration(d).map_err(BadInput::from)?;
    }
    Ok(s.with_swaps(swaps).map_err(BadInput::from)?)
}

/// `--bin-dir`, else the folder beside the running `asv`.
fn bin_dir_or_default(bin_dir: Option<PathBuf>) -> Result<PathBuf> {
    match bin_dir {
        Some(d) => Ok(d),
        None => asv::live::children::default_bin_dir(),
    }
}

/// `--plots` of `asv simulate` and `asv run`: the figures of `dir` into `dir/plots`.
fn draw_run_plots(dir: &Path, quiet: bool) -> Result<()> {
    let opts = asv::offline::report::ReportOptions::default();
    draw_plots(
        std::slice::from_ref(&dir.to_path_buf()),
        &dir.join("plots"),
        &opts,
        quiet,
    )
}

/// Draws the report plots; bad run folders are bad input (exit 2).
fn draw_plots(
    dirs: &[PathBuf],
    out: &Path,
    opts: &asv::offline::report::ReportOptions,
    quiet: bool,
) -> Result<()> {
    match asv::offline::report::report_with(dirs, out, opts) {
        Ok(files) => {
            if !quiet {
                outln!("wrote {} plot files to {}", files.len(), out.display());
            }
            Ok(())
        }
        Err(e) if e.is_bad_input() => Err(BadInput(e.to_string()).into()),
        Err(e) => Err(e.into()),
    }
}

/// What a run folder says produced it (`run.json`), beside the build and the machine.
struct Described<'a> {
    /// The subcommand.
    command: &'static str,
    scenario: &'a Scenario,
    /// The controller that starts the run.
    controller: &'a str,
    /// `simulate`, `realtime` or `lockstep`.
    mode: &'a str,
    /// Whether the folder gets `run.mcap` too.
    mcap: bool,
}

impl Described<'_> {
    fn info(&self, stamp: Stamp, dir: &Path) -> RunInfo {
        RunInfo {
            scenario: Some(asv::describe::scenario_ref(self.scenario)),
            controller: Some(self.controller.to_string()),
            mode: Some(self.mode.to_string()),
            ..asv::describe::run_info(self.command, stamp, dir)
        }
    }
}

/// Appends a row to the run's output, creating the folder (with `scenario.toml` and
/// `run.json`) at the first row, so that a run that never reaches tick 0 leaves nothing
/// behind.
fn push_row(
    output: &mut Option<RunOutput>,
    plan: &OutPlan,
    described: &Described,
    r: &TickRecord,
) -> Result<()> {
    Ok(open_output(output, plan, described)?.push(r)?)
}

/// The run's output, made (and described) the first time it is asked for.
fn open_output<'o>(
    output: &'o mut Option<RunOutput>,
    plan: &OutPlan,
    described: &Described,
) -> Result<&'o mut RunOutput> {
    if output.is_none() {
        let s = described.scenario;
        let mut o = RunOutput::create(plan, s.dt, s.ticks())?;
        o.describe(described.info(plan.stamp(), o.dir()), Some(s.text()))?;
        if described.mcap {
            o.with_mcap(&asv::output::mcap_options(s, plan.stamp()))?;
        }
        *output = Some(o);
    }
    Ok(output.as_mut().expect("made above"))
}
