//! `asv status`: the running sessions, once or every few seconds, as text or JSON.

use std::io::Write;
use std::time::Duration;

use anyhow::{Context, Result};
use asv::live::registry::SessionInfo;
use asv::output::BadInput;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print the sessions as a JSON array (with `--watch`: one array per line, JSON Lines).
    #[arg(long)]
    json: bool,
    /// Print again every SECS seconds (default 1) until interrupted.
    #[arg(long, value_name = "SECS", num_args = 0..=1, default_missing_value = "1")]
    watch: Option<f64>,
}

/// Shortest and longest `--watch` period, s.
const WATCH_LIMITS: (f64, f64) = (0.1, 3600.0);

/// Lists the running `asv run` sessions from the registry.
pub fn run(args: Args) -> Result<()> {
    let period = match args.watch {
        None => None,
        Some(s) if (WATCH_LIMITS.0..=WATCH_LIMITS.1).contains(&s) => {
            Some(Duration::from_secs_f64(s))
        }
        Some(s) => {
            return Err(BadInput(format!(
                "--watch: must be between {} and {} s, got {s}",
                WATCH_LIMITS.0, WATCH_LIMITS.1
            ))
            .into())
        }
    };
    let mut out = std::io::stdout().lock();
    loop {
        // Runs killed whole leave their shared memory: gone before they would be listed.
        asv::live::registry::sweep_dead_runs();
        let sessions = asv::live::registry::list()?;
        let text = if args.json {
            let json = match period {
                Some(_) => serde_json::to_string(&sessions),
                None => serde_json::to_string_pretty(&sessions),
            };
            json.context("sessions as JSON")? + "\n"
        } else {
            table(&sessions) + &controllers(&sessions)
        };
        out.write_all(text.as_bytes())
            .and_then(|()| out.flush())
            .context("writing to stdout")?;
        let Some(p) = period else { return Ok(()) };
        std::thread::sleep(p);
        if !args.json {
            writeln!(out).context("writing to stdout")?;
        }
    }
}

/// Each session's controllers and their states (as `ros2 control list_controllers`), below
/// the sessions; nothing before a session's first update.
fn controllers(sessions: &[SessionInfo]) -> String {
    use asv::table::{Align, Table};
    if sessions.iter().all(|s| s.controllers.is_empty()) {
        return String::new();
    }
    let mut t = Table::new(
        &[
            Align::Left,
            Align::Left,
            Align::Left,
            Align::Left,
            Align::Right,
        ],
        &["run", "controller", "state", "origin", "pid"],
    );
    for s in sessions {
        for (i, c) in s.controllers.iter().enumerate() {
            t.row(vec![
                if i == 0 { s.run.clone() } else { String::new() },
                c.controller.clone(),
                c.state.clone(),
                c.origin.clone(),
                c.pid.map_or(String::new(), |p| p.to_string()),
            ]);
        }
    }
    format!("\n{}", t.render())
}

fn table(sessions: &[SessionInfo]) -> String {
    use asv::table::{Align, Table};
    if sessions.is_empty() {
        return "no running sessions\n".into();
    }
    let mut t = Table::new(
        &[
            Align::Left,
            Align::Right,
            Align::Left,
            Align::Left,
            Align::Left,
            Align::Right,
            Align::Right,
            Align::Right,
            Align::Left,
        ],
        &[
            "run",
            "pid",
            "scenario",
            "mode",
            "controller",
            "tick",
            "misses",
            "wake p99 [µs]",
            "out",
        ],
    );
    for s in sessions {
        t.row(vec![
            s.run.clone(),
            s.pid.to_string(),
            s.scenario.clone(),
            s.mode.clone(),
            s.controller.clone(),
            format!("{}/{}", s.tick, s.ticks),
            s.deadline_misses.to_string(),
            format!("{:.0}", s.wake_p99_us),
            s.out
                .as_ref()
                .map_or(String::new(), |p| p.display().to_string()),
        ]);
    }
    t.render()
}
