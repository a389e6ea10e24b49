//! `asv echo`: a running session's samples, live, as `ros2 topic echo` (and with `--hz`,
//! `ros2 topic hz`) prints them; JSON Lines with `--json`.

use anyhow::Result;
use asv::live::echo::{echo, EchoOptions, Ended, Topic};
use serde_json::Value;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The service to watch.
    #[arg(value_enum)]
    topic: Topic,
    /// The session (its run id, from `asv status`); default: the only running one.
    #[arg(long)]
    run: Option<String>,
    /// Print the rate (samples a second, the periods' spread) once a second instead.
    #[arg(long)]
    hz: bool,
    /// One JSON object a line (JSON Lines).
    #[arg(long)]
    json: bool,
    /// Stop after N samples.
    #[arg(long, value_name = "N")]
    count: Option<u64>,
}

/// Prints the topic's samples until the run's final state, `--count`, the session's end or
/// Ctrl-C (exit 130).
pub fn run(args: Args) -> Result<()> {
    let session = asv::live::swap::find_session(args.run.as_deref())?;
    let opts = EchoOptions {
        topic: args.topic,
        count: args.count,
        hz: args.hz,
    };
    let live = || session.is_live();
    let json = args.json;
    let ended = echo(&session.run, opts, &live, &mut |v| match json {
        true => outln!("{v}"),
        false => outln!("{}", words(&v)),
    })?;
    match ended {
        Ended::Done | Ended::Gone => Ok(()),
        Ended::Interrupted => {
            Err(asv::output::Interrupted("interrupted (SIGINT/SIGTERM)".into()).into())
        }
    }
}

/// `k: 12  eta: [1.0, 2.0, 0.5]  …`: the tick first, then the fields by name.
fn words(v: &Value) -> String {
    let Some(map) = v.as_object() else {
        return v.to_string();
    };
    let mut keys: Vec<&String> = map.keys().collect();
    keys.sort_by_key(|k| (k.as_str() != "k", k.as_str()));
    keys.iter()
        .map(|k| format!("{k}: {}", map[k.as_str()]))
        .collect::<Vec<_>>()
        .join("  ")
}
