//! `asv-controller`: the paper's PID or Fuzzy-PID (`--kind`) as one controller instance of a
//! run. Everything else — standby, take-over, resume, exit — is `asv_node::run_controller`,
//! the same runtime a user's controller gets (`asv_node::controller::builtin_main`).

fn main() -> std::process::ExitCode {
    asv_node::controller::builtin_main()
}
