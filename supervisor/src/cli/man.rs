//! `asv man [SUBCOMMAND]`: the manual page (roff) of `asv` or of one subcommand, on stdout.

use std::io::Write;

use anyhow::{Context, Result};
use clap::CommandFactory;

use asv::output::BadInput;

/// The page: clap_mangen's sections, then ENVIRONMENT and EXIT STATUS as man pages have them
/// (clap_mangen would put `--help`'s closing text under EXTRA).
fn render(cmd: clap::Command, title: String) -> std::io::Result<Vec<u8>> {
    let has_subcommands = cmd.get_subcommands().next().is_some();
    let man_cmd = &cmd.clone();
    let man = clap_mangen::Man::new(cmd).title(title);
    let mut page = Vec::new();
    man.render_title(&mut page)?;
    man.render_name_section(&mut page)?;
    page.extend_from_slice(synopsis(man_cmd).as_bytes());
    man.render_description_section(&mut page)?;
    if man_cmd.get_arguments().any(|a| !a.is_hide_set()) {
        man.render_options_section(&mut page)?;
    }
    if has_subcommands {
        man.render_subcommands_section(&mut page)?;
    } else if man_cmd.get_after_help().is_some() {
        // A subcommand's own closing notes (asv's are the two sections below).
        man.render_extra_section(&mut page)?;
    }
    for (heading, block) in [
        ("ENVIRONMENT", super::ENVIRONMENT),
        ("\"EXIT STATUS\"", super::EXIT_STATUS),
    ] {
        page.extend_from_slice(section(heading, block).as_bytes());
    }
    if man_cmd.get_version().is_some() {
        man.render_version_section(&mut page)?;
    }
    Ok(page)
}

/// SYNOPSIS with each option's value (`[--duration <S>]`; clap_mangen leaves the values out).
fn synopsis(cmd: &clap::Command) -> String {
    let bin = cmd.get_bin_name().unwrap_or(cmd.get_name());
    let mut out = format!(".SH SYNOPSIS\n\\fB{}\\fR", bin.replace('-', "\\-"));
    for a in cmd.get_arguments().filter(|a| !a.is_hide_set()) {
        let value = a
            .get_value_names()
            .and_then(|v| v.first())
            .map(|v| format!(" <\\fI{v}\\fR>"))
            .filter(|_| a.get_action().takes_values());
        let word = match (a.get_long(), a.get_short()) {
            (Some(l), _) => format!("\\fB\\-\\-{}\\fR", l.replace('-', "\\-")),
            (None, Some(c)) => format!("\\fB\\-{c}\\fR"),
            (None, None) => {
                let name = a
                    .get_value_names()
                    .and_then(|v| v.first())
                    .map_or(a.get_id().as_str(), |v| v.as_str());
                out.push_str(&format!(" <\\fI{name}\\fR>"));
                continue;
            }
        };
        out.push_str(&format!(" [{word}{}]", value.unwrap_or_default()));
    }
    if cmd.get_subcommands().next().is_some() {
        out.push_str(" <\\fICOMMAND\\fR>");
    }
    out.push('\n');
    out
}

/// A roff section of `block`'s entries (`  NAME   text`, continued on indented lines), one
/// tagged paragraph each.
fn section(heading: &str, block: &str) -> String {
    let mut out = format!(".SH {heading}\n");
    for line in block.lines().skip(1) {
        let body = line.trim_start();
        if body.is_empty() {
            continue;
        }
        let escaped = body.replace('\\', "\\\\").replace('-', "\\-");
        if line.len() - body.len() == 2 {
            let (name, text) = escaped.split_once(' ').unwrap_or((&escaped, ""));
            out.push_str(&format!(".TP\n\\fB{name}\\fR\n{}\n", text.trim_start()));
        } else {
            out.push_str(&escaped);
            out.push('\n');
        }
    }
    out
}

/// Arguments of `asv man`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Read it with: asv man | man -l -\n\
    Install, e.g.: asv man > ~/.local/share/man/man1/asv.1; asv man run > ~/.local/share/man/man1/asv-run.1")]
pub struct Args {
    /// A subcommand's page (`asv-run(1)`) instead of `asv(1)`.
    #[arg(value_parser = clap::builder::PossibleValuesParser::new(PAGES))]
    subcommand: Option<String>,
}

/// The subcommands with a page: the values `asv man` takes and completes (a test keeps the
/// list equal to the subcommands).
pub const PAGES: [&str; 18] = [
    "simulate",
    "run",
    "report",
    "compare",
    "swap",
    "join",
    "status",
    "stop",
    "echo",
    "logs",
    "clean",
    "bench",
    "tune",
    "study",
    "export",
    "replay",
    "completions",
    "man",
];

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
                // clap takes a command's name as a &'static str; one page per process.
                sub.clone()
                    .name(&*Box::leak(page.clone().into_boxed_str()))
                    .bin_name(format!("asv {}", sub.get_name())),
                page,
            )
        }
    };
    let page = render(cmd, title).context("rendering the manual page")?;
    let mut out = std::io::stdout().lock();
    out.write_all(&page)
        .and_then(|()| out.flush())
        .context("writing the manual page to stdout")
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    #[test]
    fn every_subcommand_has_a_page_and_every_page_a_subcommand() {
        let cmd = super::super::Cli::command();
        let names: Vec<&str> = cmd.get_subcommands().map(|c| c.get_name()).collect();
        assert_eq!(names, super::PAGES);
    }
}
