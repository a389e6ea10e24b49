//! `asv-controller`: the paper's PID or Fuzzy-PID (`--kind`) as one controller instance of a
//! run. Everything else — standby, take-over, resume, exit — is `asv_node::run_controller`,
//! the same runtime a user's controller gets.

use asv_controller::ControllerKind;

/// The built-in controller's own argument.
#[derive(Debug, Clone, clap::Args)]
struct Kind {
    /// Controller kind: pid or fuzzy-pid.
    #[arg(long)]
    kind: ControllerKind,
}

fn main() -> std::process::ExitCode {
    asv_node::run_controller_with(|scenario, args: &Kind| Ok(scenario.controller(args.kind)))
}
