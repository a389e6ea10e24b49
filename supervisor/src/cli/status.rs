//! `asv status`: the running sessions.

use anyhow::Result;

#[derive(Debug, clap::Args)]
pub struct Args {}

/// Lists the running `asv run` sessions from the registry.
pub fn run(_: Args) -> Result<()> {
    let sessions = asv::registry::list()?;
    if sessions.is_empty() {
        println!("no running sessions");
    }
    for s in sessions {
        println!(
            "{}  pid {}  scenario {}  controller {}",
            s.run, s.pid, s.scenario, s.controller
        );
    }
    Ok(())
}
