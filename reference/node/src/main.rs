//! `asv-reference`: publishes `ref_k` (pose, velocity, acceleration) ahead of the loop.
//! Started by `asv run`; the loop is `asv_node::reference`.

fn main() -> std::process::ExitCode {
    asv_node::reference::main()
}
