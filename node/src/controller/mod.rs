//! The controller runtime: [`run_controller`] turns any [`Controller`] into a complete
//! controller process — it speaks the loop's protocol (`docs/controller-protocol.md`), waits
//! in standby, shadows, takes over bumplessly at a swap, resumes after a failure and exits
//! when superseded or stopped.
//!
//! ```no_run
//! # use asv_controller::{Command, ControlInput, Controller, Handover};
//! # struct MyLaw;
//! # impl Controller for MyLaw {
//! #     fn name(&self) -> &str { "my-law" }
//! #     fn step(&mut self, _: &ControlInput) -> Command { unimplemented!() }
//! #     fn handover(&self) -> Handover { Handover::default() }
//! #     fn restore(&mut self, _: &Handover) -> bool { false }
//! #     fn resume(&mut self, _: &ControlInput, _: &[f64; 3]) {}
//! # }
//! fn main() -> std::process::ExitCode {
//!     asv_node::run_controller(|_scenario| Ok(MyLaw))
//! }
//! ```

#[cfg(feature = "fault-injection")]
pub mod fault;
pub mod instance;
pub mod ports;
pub mod ring;
#[cfg(test)]
mod tests;

use std::process::ExitCode;

use anyhow::Result;
use asv_controller::Controller;
use clap::{Args, FromArgMatches, Parser};

use crate::args::{BadInput, NodeArgs};
use crate::scenario::Scenario;
use crate::tick::MonotonicClock;
pub use instance::{Exit, Instance, InstanceOptions, StateWait};
pub use ports::{ControllerPorts, IpcPorts};

/// The arguments the supervisor gives every controller process, besides [`NodeArgs`].
#[derive(Debug, Clone, Args)]
pub struct ControllerArgs {
    /// Epoch of this instance (1 for the first; every swap or restart adds one).
    #[arg(long, default_value_t = 1)]
    pub epoch: u32,
    /// Scheduled swap: the tick this instance becomes active at (it idles until shortly
    /// before).
    #[arg(long)]
    pub activate_at: Option<u64>,
    /// Realtime: wake this many µs before each tick and poll for the state, at first; then
    /// the margin follows the timer's measured lateness (50 µs to 2 ms), so that the
    /// controller is already polling when the state comes.
    #[arg(long, default_value_t = 1000)]
    pub wake_early_us: u64,
    /// Realtime: how to wait for the state — `block` on its event (measured best on a busy
    /// host: docs/realtime.md), `poll` from the early wake-up, or `hybrid` (poll briefly
    /// past the tick's start, then block).
    #[arg(long, value_enum, default_value_t = StateWait::Block)]
    pub wait: StateWait,
    /// Open-loop replay for `asv replay --controller-bin`: answer the input frames on stdin
    /// with commands on stdout ([`crate::replay`]) instead of joining a run.
    #[arg(long, hide = true)]
    pub replay: bool,
}

/// No arguments beyond the protocol's (for [`run_controller`]).
#[derive(Debug, Clone, Args)]
pub struct NoArgs {}

#[derive(Debug, Parser)]
#[command(about = "An ASV controller process (started by `asv run` or `asv swap`)")]
struct ProcessArgs<A: Args> {
    #[command(flatten)]
    node: NodeArgs,
    #[command(flatten)]
    controller: ControllerArgs,
    #[command(flatten)]
    extra: A,
}

/// A complete controller process around the law `make` builds from the run's scenario:
/// parses the protocol's arguments, runs the instance, and returns the exit code (2 when
/// `make` refuses the scenario with a [`crate::scenario::ScenarioError`] or [`BadInput`]).
pub fn run_controller<C, F>(make: F) -> ExitCode
where
    C: Controller,
    F: FnOnce(&Scenario) -> Result<C>,
{
    run_controller_with::<NoArgs, C, _>(|scenario, _| make(scenario))
}

/// [`run_controller`] for a process with arguments of its own (`A`, a clap `Args` struct;
/// the built-in `asv-controller` takes `--kind`).
pub fn run_controller_with<A, C, F>(make: F) -> ExitCode
where
    A: Args + FromArgMatches,
    C: Controller,
    F: FnOnce(&Scenario, &A) -> Result<C>,
{
    asv_ipc::owner_only_umask();
    crate::init_process_tracing();
    crate::die_with_parent();
    let args = ProcessArgs::<A>::parse();
    let who = std::env::args()
        .next()
        .and_then(|a| {
            std::path::Path::new(&a)
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
        })
        .unwrap_or_else(|| "controller".into());
    crate::exit_code(run(&args, make), &who)
}

fn run<A, C, F>(args: &ProcessArgs<A>, make: F) -> Result<()>
where
    A: Args,
    C: Controller,
    F: FnOnce(&Scenario, &A) -> Result<C>,
{
    args.node.apply_cpu("controller")?;
    let scenario = args.node.load_scenario()?;
    let law = make(&scenario, &args.extra)?;
    let name = law.name();
    let wire_name = crate::wire::law_name(name).ok_or_else(|| {
            BadInput(format!(
                "controller name `{name}`: must be 1 to 32 lowercase letters, digits or `-`, starting with a letter"
            ))
        })?;
    if args.controller.replay {
        let mut law = law;
        crate::replay::serve(&mut law, std::io::stdin().lock(), std::io::stdout().lock())?;
        return Ok(());
    }
    let epoch = args.controller.epoch;
    #[cfg(feature = "fault-injection")]
    let fault = fault::from_env(epoch).map_err(BadInput)?;
    let ports = IpcPorts::open(&args.node.prefix, epoch, wire_name)?;
    crate::apply_rt_priority(args.node.rt_priority, "controller");
    let opts = InstanceOptions {
        epoch,
        activate_at: args.controller.activate_at,
        lockstep: args.node.lockstep,
        no_spin: args.node.no_spin,
        wake_early_ns: args.node.spin_ns(args.controller.wake_early_us * 1_000),
        wait: args.controller.wait,
        watchdog_ns: args.node.watchdog_ns(),
        heartbeat_ns: heartbeat_ns(scenario.realtime.hang_timeout),
        dt: scenario.dt,
        command_deadline: scenario.realtime.command_deadline,
        #[cfg(feature = "fault-injection")]
        fault,
    };
    let clock = MonotonicClock;
    Instance::new(law, wire_name, ports, &clock, opts).run()?;
    Ok(())
}

/// The built-in controller's own argument (`asv-controller --kind`).
#[derive(Debug, Clone, Args)]
pub struct BuiltinKind {
    /// Controller kind: pid or fuzzy-pid.
    #[arg(long)]
    pub kind: asv_controller::ControllerKind,
}

/// The `asv-controller` process: the paper's PID or Fuzzy-PID (`--kind`) over
/// [`run_controller_with`], the same runtime a user's controller gets.
pub fn builtin_main() -> ExitCode {
    run_controller_with(|scenario, args: &BuiltinKind| Ok(scenario.controller(args.kind)))
}

/// While it waits longer than usual for a state, a controller says it is alive, well within
/// the supervisor's hang timeout (a plant that does not tick is not the controller's hang):
/// a quarter of it, between 1 and 50 ms.
pub fn heartbeat_ns(hang_timeout_s: f64) -> u64 {
    ((hang_timeout_s * 1e9) as u64 / 4).clamp(1_000_000, 50_000_000)
}
