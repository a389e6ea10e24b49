//! `asv`: the user's entry point to the ASV loop. The subcommands live in `cli/`, one file each.
//!
//! `asv` is also a multi-call binary, as busybox is: started under the name of a loop process
//! (`asv-plant`, `asv-controller`, `asv-reference`, `asv-pingpong`), it is that process, from
//! the same library function as the process's own binary. So `cargo install --path
//! supervisor` alone gives a working `asv`: where the separate binaries are not beside it,
//! `asv` starts itself under their names (`asv::live::children::Program`).

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    if let Some(code) = run_as_process() {
        return code;
    }
    asv_ipc::owner_only_umask();
    cli::init_tracing();
    cli::exit_code(cli::Cli::parse_args().run())
}

/// The loop process named by `argv[0]`, run to its end; `None` when it names `asv`.
fn run_as_process() -> Option<ExitCode> {
    let argv0 = std::env::args_os().next()?;
    let name = std::path::Path::new(&argv0).file_name()?.to_str()?;
    Some(match name {
        "asv-plant" => asv_node::plant::main(),
        "asv-controller" => asv_node::controller::builtin_main(),
        "asv-reference" => asv_node::reference::main(),
        "asv-pingpong" => asv_ipc::pingpong::main(),
        _ => return None,
    })
}
