//! `asv-bridge`: carries one run's samples between the vessel's host and the shore's over
//! zenoh. `asv-bridge vessel` runs beside the plant, `asv-bridge shore` beside the
//! controllers. See `docs/remote.md`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::mpsc::SyncSender;

use anyhow::{Context, Result};
use asv_remote::config::{parse_endpoint, zenoh_config, Role};
use asv_remote::counts::Counts;
use asv_remote::keys::Keys;
use asv_remote::{credentials, files, shore, vessel};
use clap::{Args, Parser, Subcommand};

/// Exit code for input refused up front (as the loop's processes: 2).
const EXIT_BAD_INPUT: u8 = 2;
/// Largest scenario file served.
const MAX_SCENARIO: u64 = shore::MAX_SCENARIO_LEN as u64;

/// Input refused before anything started.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct BadInput(String);

#[derive(Debug, Parser)]
#[command(
    name = "asv-bridge",
    about = "Carries an ASV run's samples between two hosts over zenoh"
)]
struct Cli {
    #[command(subcommand)]
    mode: Mode,
}

#[derive(Debug, Subcommand)]
enum Mode {
    /// Beside the plant: the run's samples out, the shore's checked commands in.
    Vessel(VesselArgs),
    /// Beside the controllers: the vessel's samples mirrored into this host's run.
    Shore(ShoreArgs),
    /// The Zenoh baseline of `asv bench --remote`: a ping-pong over the bridge's link
    /// settings, with a state's and a command's message, against a pong of its own.
    Pingpong(PingArgs),
    /// The pong side of `pingpong` (started by it).
    Pong(PongArgs),
}

#[derive(Debug, Args)]
struct PingArgs {
    /// Round trips timed (after 100 untimed ones).
    #[arg(long, default_value_t = 10_000)]
    round_trips: u64,
    /// One round trip every PERIOD µs (the loop's tick); default: back to back.
    #[arg(long, value_name = "PERIOD")]
    period_us: Option<u64>,
    /// Print one JSON line (what `asv bench` reads) instead of a sentence.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
struct PongArgs {
    /// Loopback endpoint to listen on, tcp/127.0.0.1:PORT.
    #[arg(long)]
    listen: String,
}

#[derive(Debug, Args)]
struct Common {
    /// Run id as `asv` prints it (asv_<16 hex>_): names the zenoh keys.
    #[arg(long)]
    run: String,
    /// iceoryx2 run prefix on this host (usually the run id).
    #[arg(long)]
    prefix: String,
    /// `user:password` lines (zenoh's dictionary format), mode 0600, owned by you.
    #[arg(long)]
    credentials: Option<PathBuf>,
    /// Where to write the counters (JSON, 0600) at exit.
    #[arg(long)]
    stats: Option<PathBuf>,
}

#[derive(Debug, Args)]
struct VesselArgs {
    #[command(flatten)]
    common: Common,
    /// Endpoint to listen on, tcp/IP:PORT (beyond loopback only with --credentials).
    #[arg(long)]
    listen: String,
    /// The run's scenario file, served to the shore.
    #[arg(long)]
    scenario: PathBuf,
}

#[derive(Debug, Args)]
struct ShoreArgs {
    #[command(flatten)]
    common: Common,
    /// The vessel's endpoint, tcp/IP:PORT.
    #[arg(long)]
    connect: String,
    /// Where to write the scenario fetched from the vessel (0600).
    #[arg(long)]
    scenario_out: Option<PathBuf>,
}

fn main() -> ExitCode {
    asv_ipc::owner_only_umask();
    init_tracing();
    files::die_with_parent();
    let cli = Cli::parse();
    let result = match &cli.mode {
        Mode::Vessel(a) => run_vessel(a),
        Mode::Shore(a) => run_shore(a),
        Mode::Pingpong(a) => run_pingpong(a),
        Mode::Pong(a) => run_pong(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("asv-bridge: error: {e:#}");
            if e.downcast_ref::<BadInput>().is_some() {
                ExitCode::from(EXIT_BAD_INPUT)
            } else {
                ExitCode::from(1)
            }
        }
    }
}

/// stderr at `warn` unless `RUST_LOG` says otherwise; zenoh's own chatter only at error
/// (its connection retries would bury our one clear message).
fn init_tracing() {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| EnvFilter::new("warn,iceoryx2=error,zenoh=error"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .try_init();
}

/// The run's keys, its prefix and credentials, checked.
fn common(c: &Common) -> Result<(Keys, Option<credentials::Credentials>)> {
    let keys = Keys::new(&c.run).ok_or_else(|| {
        BadInput(format!(
            "--run {}: not a run id (asv_<16 lowercase hex>_, as asv prints it)",
            c.run
        ))
    })?;
    asv_ipc::validate_prefix(&c.prefix)
        .map_err(|e| BadInput(format!("--prefix {}: {e}", c.prefix)))?;
    let creds = match &c.credentials {
        Some(p) => Some(credentials::load(p).map_err(|e| BadInput(e.to_string()))?),
        None => None,
    };
    Ok((keys, creds))
}

/// The scenario file's text: a regular file of at most 1 MiB of UTF-8 (read as every other
/// input is, [`asv_files::read_text`]).
fn read_scenario(path: &Path) -> Result<String> {
    asv_files::read_text(path, MAX_SCENARIO, asv_files::Links::Follow)
        .map_err(|reason| BadInput(format!("{}: {reason}", path.display())).into())
}

fn write_stats(path: Option<&PathBuf>, counts: &Counts) -> Result<()> {
    if let Some(p) = path {
        asv_files::replace_file(p, counts.to_json().as_bytes())
            .with_context(|| format!("{}: cannot write the stats", p.display()))?;
    }
    Ok(())
}

/// Prints `ready` (one line, flushed: a caller waits on it) once the three threads (up,
/// down, swap) said their ports are open; nothing if one failed first.
fn announce_ready() -> (SyncSender<()>, std::thread::JoinHandle<()>) {
    let (tx, rx) = std::sync::mpsc::sync_channel(3);
    let printer = std::thread::spawn(move || {
        if (0..3).all(|_| rx.recv().is_ok()) {
            asv_remote::say("ready");
        }
    });
    (tx, printer)
}

fn run_vessel(a: &VesselArgs) -> Result<()> {
    let (keys, creds) = common(&a.common)?;
    let listen = parse_endpoint("--listen", &a.listen).map_err(|e| BadInput(e.to_string()))?;
    let config = zenoh_config(Role::Vessel { listen }, creds.as_ref())
        .map_err(|e| BadInput(e.to_string()))?;
    let opts = vessel::VesselOptions {
        keys,
        prefix: a.common.prefix.clone(),
        scenario: read_scenario(&a.scenario)?,
    };
    let (ready, printer) = announce_ready();
    let counts = vessel::run(config, &opts, ready);
    let _ = printer.join();
    write_stats(a.common.stats.as_ref(), &counts?)
}

fn run_shore(a: &ShoreArgs) -> Result<()> {
    let (keys, creds) = common(&a.common)?;
    let connect = parse_endpoint("--connect", &a.connect).map_err(|e| BadInput(e.to_string()))?;
    let config = zenoh_config(Role::Shore { connect }, creds.as_ref())
        .map_err(|e| BadInput(e.to_string()))?;
    let session = shore::connect(config, &a.connect)?;
    let scenario = shore::fetch_scenario(&session, &keys)?;
    if let Some(p) = &a.scenario_out {
        asv_files::replace_file(p, scenario.as_bytes())
            .with_context(|| format!("{}: cannot write the scenario", p.display()))?;
    }
    let opts = shore::ShoreOptions {
        keys,
        prefix: a.common.prefix.clone(),
        endpoint: a.connect.clone(),
    };
    let (ready, printer) = announce_ready();
    let counts = shore::run(session, &opts, ready);
    let _ = printer.join();
    write_stats(a.common.stats.as_ref(), &counts?)
}

/// The pong of `asv-bridge pingpong`: loopback only (no credentials), until SIGTERM.
fn run_pong(a: &PongArgs) -> Result<()> {
    let listen = parse_endpoint("--listen", &a.listen).map_err(|e| BadInput(e.to_string()))?;
    if !listen.ip().is_loopback() {
        return Err(BadInput(format!(
            "--listen {}: the pong listens on loopback only",
            a.listen
        ))
        .into());
    }
    asv_remote::pingpong::pong(listen, || asv_remote::say("ready"))?;
    Ok(())
}

/// Starts `asv-bridge pong` on a free loopback port, times the round trips, stops it.
fn run_pingpong(a: &PingArgs) -> Result<()> {
    use std::io::BufRead;
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .context("finding a free loopback port")?
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut pong = std::process::Command::new(std::env::current_exe()?)
        .args(["pong", "--listen", &endpoint])
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .context("starting the pong")?;
    let stdout = pong.stdout.take().context("the pong's stdout")?;
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stdout)
            .lines()
            .map_while(Result::ok)
            .take(4)
        {
            let _ = tx.send(line);
        }
    });
    let ready = rx.recv_timeout(std::time::Duration::from_secs(10));
    let result = match ready {
        Ok(l) if l == "ready" => {
            let connect =
                parse_endpoint("--connect", &endpoint).map_err(|e| BadInput(e.to_string()))?;
            let period = a.period_us.map(std::time::Duration::from_micros);
            asv_remote::pingpong::ping(connect, a.round_trips, period).map_err(anyhow::Error::from)
        }
        _ => Err(anyhow::anyhow!("the pong did not start")),
    };
    // SAFETY: kill has no memory preconditions; the pid is our unreaped child's.
    unsafe { libc::kill(pong.id() as i32, libc::SIGTERM) };
    let _ = pong.wait();
    let report = result?;
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        let r = &report.rtt_us;
        println!(
            "zenoh over tcp loopback, {} round trips of {}+{} bytes: p50 {:.1} us, p99 {:.1} us, max {:.1} us, {:.0} round trips/s",
            report.round_trips, report.payload_bytes[0], report.payload_bytes[1], r.p50, r.p99, r.max, report.round_trips_per_s
        );
    }
    Ok(())
}
