//! `asv man [SUBCOMMAND]`: the manual page (roff) of `asv` or of one subcommand, on stdout.

use std::io::Write;

use anyhow::{Context, Result};
use clap::CommandFactory;

use asv::output::BadInput;

/// Arguments of `asv man`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Read it with: asv man | man -l -\n\
    Install, e.g.: asv man > ~/.local/share/man/man1/asv.1; asv man run > ~/.local/share/man/man1/asv-run.1")]
pub struct Args {
    /// A subcommand's page (`asv-run(1)`) instead of `asv(1)`.
    subcommand: Option<String>,
}

pub fn run(args: Args) -> Result<()> {
    let asv = super::Cli::command();
    let (cmd, title) = match &args.subcommand {
        None => (asv, "asv".to_string()),
        Some(name) => {
            let names: Vec<String> = asv
                .get_subcommands()
                .map(|c| c.get_name().to_string())
                .collect();
            let Some(sub) = asv.find_subcommand(name) else {
                return Err(BadInput(format!(
                    "man: `{name}` is not a subcommand (one of {})",
                    names.join(", ")
                ))
                .into());
            };
            // The page's name and title say which command it documents: asv-run(1).
            let page = format!("asv-{}", sub.get_name());
            (
                sub.clone().bin_name(format!("asv {}", sub.get_name())),
                page,
            )
        }
    };
    let mut page = Vec::new();
    clap_mangen::Man::new(cmd)
        .title(title)
        .render(&mut page)
        .context("rendering the manual page")?;
    let mut out = std::io::stdout().lock();
    out.write_all(&page)
        .and_then(|()| out.flush())
        .context("writing the manual page to stdout")
}
