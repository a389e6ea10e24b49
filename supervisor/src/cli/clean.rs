//! `asv clean`: removes the shared memory of runs that died whole (every process killed at
//! once), which `asv run` and `asv status` also do in passing.

use anyhow::Result;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print nothing.
    #[arg(long, short)]
    quiet: bool,
}

/// Removes dead runs' files and says which.
pub fn run(args: Args) -> Result<()> {
    let removed = asv::live::registry::sweep_dead_runs();
    if !args.quiet {
        for r in &removed {
            outln!("removed {} ({} files)", r.prefix, r.files);
        }
        outln!("{} dead runs removed", removed.len());
    }
    Ok(())
}
