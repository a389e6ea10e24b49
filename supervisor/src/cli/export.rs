//! `asv export`: a finished run folder in a format other tools open.

use std::path::PathBuf;

use anyhow::Result;
use asv::offline::export::{export_mcap, ExportError};
use asv::output::BadInput;
use asv_run_folder::record::mcap_log::RUN_MCAP;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// A run folder (log.csv, and timing.csv for `asv run` folders).
    dir: PathBuf,
    /// Write run.mcap: for Foxglove, rerun and the MCAP tools (the only format so far).
    #[arg(long, required = true)]
    mcap: bool,
    /// The file to write (default: DIR/run.mcap).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Replace the file if it exists.
    #[arg(long)]
    force: bool,
}

pub fn run(args: Args) -> Result<()> {
    let target = args.out.clone().unwrap_or_else(|| args.dir.join(RUN_MCAP));
    let (Some(name), parent) = (target.file_name(), target.parent()) else {
        return Err(BadInput(format!("--out: {}: not a file name", target.display())).into());
    };
    let name = name.to_string_lossy().into_owned();
    let out_dir = match parent {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    match std::fs::symlink_metadata(&target) {
        Ok(m) if m.is_dir() => {
            return Err(BadInput(format!("{}: is a folder", target.display())).into())
        }
        Ok(_) if !args.force => {
            return Err(BadInput(format!(
                "{}: exists (pass --force to replace it)",
                target.display()
            ))
            .into())
        }
        _ => {}
    }
    if !out_dir.is_dir() {
        return Err(BadInput(format!("{}: no such folder", out_dir.display())).into());
    }
    let rows = export_mcap(&args.dir, &out_dir, &name).map_err(|e| match e {
        ExportError::Bad(b) => anyhow::Error::from(b),
        ExportError::Write(w) => w.into(),
    })?;
    outln!("wrote {} ({rows} ticks)", target.display());
    Ok(())
}
