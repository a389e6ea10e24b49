//! `asv completions SHELL`: the shell's completion script for `asv`, on stdout.

use std::io::Write;

use anyhow::{Context, Result};
use clap::CommandFactory;

/// Arguments of `asv completions`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Install, e.g.: asv completions bash > ~/.local/share/bash-completion/completions/asv\n\
    zsh: asv completions zsh > ~/.zfunc/_asv (with ~/.zfunc in fpath)\n\
    fish: asv completions fish > ~/.config/fish/completions/asv.fish"
)]
pub struct Args {
    /// The shell to complete for.
    #[arg(value_enum)]
    shell: clap_complete::Shell,
}

pub fn run(args: Args) -> Result<()> {
    let mut script = Vec::new();
    clap_complete::generate(args.shell, &mut super::Cli::command(), "asv", &mut script);
    let mut out = std::io::stdout().lock();
    out.write_all(&script)
        .and_then(|()| out.flush())
        .context("writing the completion script to stdout")
}
