//! `asv-plant`: publishes `state_k`, applies the accepted `cmd_k` (or the failsafe) over the
//! tick and integrates the vessel (`asv_plant::Plant`). Started by `asv run`; the loop is
//! `asv_node::plant`.

fn main() -> std::process::ExitCode {
    asv_node::plant::main()
}
