//! `asv-pingpong`: the ping-pong latency bench of the transports the ASV loop could use
//! (`asv_ipc::pingpong`).

fn main() -> std::process::ExitCode {
    asv_ipc::pingpong::main()
}
