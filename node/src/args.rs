//! The command line the supervisor gives every loop process, and how a process's result
//! becomes its exit code (SPEC §7: 0, 2 for bad input, 1 otherwise).

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use crate::scenario::{Scenario, ScenarioError};

/// Input the user must fix (a bad scenario or argument): the process exits with code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

impl From<ScenarioError> for BadInput {
    fn from(e: ScenarioError) -> Self {
        BadInput(e.to_string())
    }
}

/// The exit code of a process that refused its input (clap's own for bad arguments too).
pub const EXIT_BAD_INPUT: u8 = 2;

/// A loop that ended because it was told to (the supervisor's stop, or SIGINT/SIGTERM, which
/// only the supervisor sends a loop process): exit 1, as before, but no `error:` line, since
/// the supervisor reports the stop itself (Ctrl-C printed four error lines, two interleaved).
#[derive(Debug, thiserror::Error)]
#[error("stopped at tick {0}")]
pub struct Stopped(pub u64);

/// Whether `e` is a stop the process was asked for ([`Stopped`], or the termination request
/// a blocking wait returned).
fn asked_to_stop(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<Stopped>().is_some()
            || matches!(
                c.downcast_ref::<asv_ipc::IpcError>(),
                Some(asv_ipc::IpcError::TerminationRequested)
            )
    })
}

/// Writes `line` to stderr in one `write`, so that the lines of processes sharing a terminal
/// never interleave mid-line (`eprintln!` writes each piece of its format apart).
pub fn write_stderr_line(line: &str) {
    use std::io::Write;
    let mut text = String::with_capacity(line.len() + 1);
    text.push_str(line);
    text.push('\n');
    let _ = std::io::stderr().lock().write_all(text.as_bytes());
}

/// The process exit code for a loop's result: 0, 2 for bad input, 1 otherwise (with the
/// error on stderr, unless the loop was asked to stop).
pub fn exit_code(result: Result<()>, who: &str) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            if asked_to_stop(&e) {
                tracing::debug!("{who}: {e:#}");
                return std::process::ExitCode::from(1);
            }
            write_stderr_line(&format!("{who}: error: {e:#}"));
            if e.downcast_ref::<BadInput>().is_some() || e.downcast_ref::<ScenarioError>().is_some()
            {
                std::process::ExitCode::from(EXIT_BAD_INPUT)
            } else {
                std::process::ExitCode::from(1)
            }
        }
    }
}

/// Arguments every loop process takes (the supervisor passes them; users need not).
#[derive(Debug, Clone, Args)]
pub struct NodeArgs {
    /// iceoryx2 prefix of the run (every service and file of the run carries it).
    #[arg(long)]
    pub prefix: String,
    /// Scenario file.
    #[arg(long)]
    pub scenario: PathBuf,
    /// Run length override in seconds.
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Lockstep mode: no sleeping, wait for peers however long it takes.
    #[arg(long)]
    pub lockstep: bool,
    /// SCHED_FIFO priority (1–99) and mlockall, where permitted.
    #[arg(long)]
    pub rt_priority: Option<i32>,
    /// Never busy-poll: every wait blocks on the event (the baseline the spinning is measured
    /// against).
    #[arg(long)]
    pub no_spin: bool,
    /// Lockstep watchdog: give up when a peer has said nothing for this many seconds.
    #[arg(long, default_value_t = 5.0)]
    pub watchdog: f64,
    /// Run only on these CPUs (comma-separated; `asv run --cpu` validated them).
    #[arg(long, value_delimiter = ',')]
    pub cpu: Vec<usize>,
}

impl NodeArgs {
    /// The scenario, with the duration override applied (refusals are bad input).
    pub fn load_scenario(&self) -> Result<Scenario> {
        let s = Scenario::load(&self.scenario).map_err(BadInput::from)?;
        match self.duration {
            Some(d) => Ok(s.with_duration(d).map_err(BadInput::from)?),
            None => Ok(s),
        }
    }

    /// Pins this process to `--cpu`, if given (a CPU it may not run on is bad input).
    pub fn apply_cpu(&self, who: &str) -> Result<()> {
        if self.cpu.is_empty() {
            return Ok(());
        }
        let on =
            crate::process::pin_to_cpus(&self.cpu).map_err(|e| BadInput(format!("--cpu: {e}")))?;
        tracing::info!("{who}: pinned to CPUs {on:?}");
        Ok(())
    }

    /// `ns`, or 0 with `--no-spin`.
    pub fn spin_ns(&self, ns: u64) -> u64 {
        if self.no_spin {
            0
        } else {
            ns
        }
    }

    /// The watchdog as a duration in ns.
    pub fn watchdog_ns(&self) -> u64 {
        (self.watchdog.max(0.1) * 1e9) as u64
    }
}
