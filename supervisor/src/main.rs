//! `asv`: the user's entry point to the ASV loop. The subcommands live in `cli/`, one file each.

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    asv_ipc::owner_only_umask();
    cli::init_tracing();
    cli::exit_code(cli::Cli::parse().run())
}
