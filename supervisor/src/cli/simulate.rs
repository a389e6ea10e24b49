//! `asv simulate`: the whole loop in one process.

use anyhow::Result;
use asv::metrics;
use asv::output::{BadInput, RunOutput};
use asv::sim::{simulate_into, SimOptions};

use super::{draw_run_plots, push_row, Described, ScenarioArgs};

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Also draw the plots (SVG and PNG) into DIR/plots.
    #[arg(long)]
    plots: bool,
    /// Do not print the metrics table.
    #[arg(long, short)]
    quiet: bool,
}

/// Simulates the scenario and writes log.csv and metrics.json (and the plots with --plots).
pub fn run(args: Args) -> Result<()> {
    let Args {
        scenario: scenario_args,
        plots,
        quiet,
    } = args;
    let scenario = scenario_args.load()?;
    let kind = scenario_args.kind(&scenario);
    let plan = scenario_args.out_plan(&scenario, kind.name(), "simulate")?;
    let described = Described {
        command: "simulate",
        scenario: &scenario,
        controller: kind.name(),
        mode: "simulate",
        mcap: scenario_args.mcap,
    };
    tracing::info!(scenario = %scenario.name, controller = %kind, ticks = scenario.ticks(), "simulating in process");
    let mut output: Option<RunOutput> = None;
    simulate_into(
        &scenario,
        &SimOptions {
            controller: kind,
            swaps: scenario.swaps_in_run(),
        },
        &mut |r| push_row(&mut output, &plan, &described, r),
    )?;
    let Some(output) = output else {
        return Err(BadInput("--duration: the run has no ticks".into()).into());
    };
    let dir = output.dir().to_path_buf();
    let m = output.finish(&scenario.name, true, None)?;
    match quiet {
        // Quiet still names the folder, alone on its line, for scripts.
        true => outln!("{}", dir.display()),
        false => {
            if let Some(m) = &m {
                out!("{}", metrics::table(m));
            }
            outln!("wrote {}", dir.display());
        }
    }
    if plots {
        draw_run_plots(&dir, quiet)?;
    }
    Ok(())
}
