//! Ping-pong latency bench of the transports the ASV loop could use.
//!
//! `asv-pingpong --transport iox-block|iox-spin|uds [--round-trips N] [--warmup W] [--json]`
//!
//! The binary re-executes itself as the echo peer (a second process), sends a 128-byte
//! payload back and forth `W + N` times and reports round trips per second and the
//! round-trip-time percentiles of the last `N`:
//!
//! - `iox-block`: iceoryx2 publish-subscribe + paired events, both sides block on the
//!   listener (what a 10 ms tick loop does).
//! - `iox-spin`: the same, but each side busy-polls its subscriber for up to `--spin-us`
//!   (default 20 µs) before blocking.
//! - `uds`: a `std::os::unix::net::UnixStream` through a socket in a temporary directory.
//!
//! Each run uses its own iceoryx2 prefix and removes its files afterwards. `--json` prints
//! one line for machines.

use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
use std::process::{Child, Command, ExitCode};
use std::time::{Duration, Instant};

use crate::{remove_prefix_files, unique_prefix, ReceiverOptions, ServiceSpec, Session};
use clap::{Parser, ValueEnum};
use hdrhistogram::Histogram;
use iceoryx2::prelude::ZeroCopySend;

/// The 128-byte message; `seq == QUIT` ends the echo peer.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("asv::bench::Ping")]
struct Ping {
    seq: u64,
    fill: [u64; 15],
}

const PAYLOAD_BYTES: usize = core::mem::size_of::<Ping>();
const _: () = assert!(PAYLOAD_BYTES == 128);
const QUIT: u64 = u64::MAX;
const HELLO: u64 = u64::MAX - 1;
/// A peer that does not answer within this time is considered gone.
const PEER_TIMEOUT: Duration = Duration::from_secs(10);

const PING: ServiceSpec = ServiceSpec {
    name: "bench/ping",
    event_name: "bench/ping/event",
    subscriber_max_buffer_size: 4,
    default_buffer_size: 4,
    history_size: 0,
    max_publishers: 1,
    max_subscribers: 1,
    max_nodes: 4,
};
const PONG: ServiceSpec = ServiceSpec {
    name: "bench/pong",
    event_name: "bench/pong/event",
    ..PING
};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Transport {
    IoxBlock,
    IoxSpin,
    Uds,
}

impl Transport {
    fn name(self) -> &'static str {
        match self {
            Transport::IoxBlock => "iox-block",
            Transport::IoxSpin => "iox-spin",
            Transport::Uds => "uds",
        }
    }
}

#[derive(Debug, Parser)]
#[command(about = "Round-trip latency of iceoryx2 (blocking / spinning) vs. a unix socket")]
struct Args {
    /// Transport to measure.
    #[arg(long, value_enum)]
    transport: Transport,
    /// Measured round trips.
    #[arg(long, default_value_t = 20_000)]
    round_trips: u64,
    /// Unmeasured round trips before.
    #[arg(long, default_value_t = 1_000)]
    warmup: u64,
    /// iox-spin: how long to busy-poll before blocking, in µs.
    #[arg(long, default_value_t = 20)]
    spin_us: u64,
    /// Pace the round trips on absolute deadlines this many µs apart (0: back to back), so
    /// that the baseline sees what a 10 ms control loop sees: idle, cold cores between ticks.
    #[arg(long, default_value_t = 0)]
    interval_us: u64,
    /// Print one JSON line instead of text.
    #[arg(long)]
    json: bool,
    /// iceoryx2 run prefix (default: a fresh unique one); its files are removed afterwards.
    #[arg(long)]
    prefix: Option<String>,
    /// Internal: run as the echo peer with this iceoryx2 prefix.
    #[arg(long, hide = true)]
    echo_prefix: Option<String>,
    /// Internal: run as the uds echo peer connecting to this socket.
    #[arg(long, hide = true)]
    echo_socket: Option<PathBuf>,
}

type BoxError = Box<dyn std::error::Error>;

/// The `asv-pingpong` process: measures, or echoes as the peer it started.
pub fn main() -> ExitCode {
    let args = Args::parse();
    let result = if let Some(prefix) = &args.echo_prefix {
        iox_echo(&args, prefix)
    } else if let Some(path) = &args.echo_socket {
        uds_echo(path)
    } else {
        measure(&args)
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("asv-pingpong: {e}");
            ExitCode::FAILURE
        }
    }
}

fn ping(seq: u64) -> Ping {
    Ping {
        seq,
        fill: [seq; 15],
    }
}

fn spin(args: &Args) -> Duration {
    match args.transport {
        Transport::IoxSpin => Duration::from_micros(args.spin_us),
        _ => Duration::ZERO,
    }
}

fn spawn_peer(args: &Args, peer_arg: (&str, &std::ffi::OsStr)) -> Result<Child, BoxError> {
    use std::os::unix::process::CommandExt;
    let exe = std::env::current_exe()?;
    // The same name as ours: `asv` runs this bench as a multi-call binary by its name.
    let name = std::env::args_os()
        .next()
        .unwrap_or_else(|| "asv-pingpong".into());
    Ok(Command::new(exe)
        .arg0(name)
        .arg("--transport")
        .arg(args.transport.name())
        .arg("--spin-us")
        .arg(args.spin_us.to_string())
        .arg(peer_arg.0)
        .arg(peer_arg.1)
        .spawn()?)
}

/// Runs `f` with the peer, then always reaps the peer and cleans up.
fn measure(args: &Args) -> Result<(), BoxError> {
    let total = args.warmup + args.round_trips;
    let mut hist = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)?;
    let elapsed = match args.transport {
        Transport::IoxBlock | Transport::IoxSpin => {
            let prefix = match &args.prefix {
                Some(p) => p.clone(),
                None => unique_prefix("asvbench"),
            };
            let r = iox_measure(args, &prefix, total, &mut hist);
            let _ = remove_prefix_files(&prefix);
            r?
        }
        Transport::Uds => uds_measure(args, total, &mut hist)?,
    };
    report(args, elapsed, &hist);
    Ok(())
}

fn finish_peer(mut child: Child, ok: bool) -> Result<(), BoxError> {
    if !ok {
        let _ = child.kill();
    }
    let status = child.wait()?;
    if ok && !status.success() {
        return Err(format!("echo peer failed: {status}").into());
    }
    Ok(())
}

fn iox_measure(
    args: &Args,
    prefix: &str,
    total: u64,
    hist: &mut Histogram<u64>,
) -> Result<Duration, BoxError> {
    let session = Session::open(prefix, "pingpong-client")?;
    let tx = session.sender_on::<Ping>(&PING)?;
    let rx = session.receiver_on::<Ping>(&PONG, ReceiverOptions::default())?;
    let child = spawn_peer(args, ("--echo-prefix", prefix.as_ref()))?;
    let mut run = || -> Result<Duration, BoxError> {
        // The peer says hello once its ports exist.
        match rx.recv_blocking(PEER_TIMEOUT)? {
            Some(p) if p.seq == HELLO => {}
            other => return Err(format!("no hello from the echo peer: {other:?}").into()),
        }
        let spin = spin(args);
        let elapsed = timed_round_trips(args, total, hist, |seq| {
            tx.send(ping(seq))?;
            let pong = rx
                .recv_spin_then_block(spin, PEER_TIMEOUT)?
                .ok_or("echo peer timed out")?;
            Ok(pong.seq)
        })?;
        tx.send(ping(QUIT))?;
        Ok(elapsed)
    };
    let result = run();
    finish_peer(child, result.is_ok())?;
    result
}

fn iox_echo(args: &Args, prefix: &str) -> Result<(), BoxError> {
    let session = Session::open(prefix, "pingpong-echo")?;
    let rx = session.receiver_on::<Ping>(&PING, ReceiverOptions::default())?;
    let tx = session.sender_on::<Ping>(&PONG)?;
    tx.send(ping(HELLO))?;
    let spin = spin(args);
    loop {
        let p = rx
            .recv_spin_then_block(spin, PEER_TIMEOUT)?
            .ok_or("client timed out")?;
        if p.seq == QUIT {
            return Ok(());
        }
        tx.send(p)?;
    }
}

/// Times `total` round trips of `exchange` (send ping `seq`, return the pong's sequence
/// number), the same way for every transport: paced with `--interval-us`, the first
/// `--warmup` ones left out of `hist` and of the time returned.
fn timed_round_trips(
    args: &Args,
    total: u64,
    hist: &mut Histogram<u64>,
    mut exchange: impl FnMut(u64) -> Result<u64, BoxError>,
) -> Result<Duration, BoxError> {
    let mut start = Instant::now();
    let t0 = crate::monotonic_ns();
    for seq in 0..total {
        if seq == args.warmup {
            start = Instant::now();
        }
        pace(args, t0, seq);
        let t = Instant::now();
        let pong = exchange(seq)?;
        let rtt = t.elapsed();
        if pong != seq {
            return Err(format!("pong {pong} for ping {seq}").into());
        }
        if seq >= args.warmup {
            hist.record(rtt.as_nanos().max(1) as u64)?;
        }
    }
    Ok(start.elapsed())
}

/// With `--interval-us`, sleeps until round trip `seq`'s absolute start `t0 + seq·interval`.
fn pace(args: &Args, t0: u64, seq: u64) {
    if args.interval_us > 0 {
        let _ = crate::sleep_until_ns(t0 + (seq + 1) * args.interval_us * 1_000);
    }
}

fn as_bytes(p: &Ping) -> [u8; PAYLOAD_BYTES] {
    let mut out = [0u8; PAYLOAD_BYTES];
    out[..8].copy_from_slice(&p.seq.to_ne_bytes());
    for (i, f) in p.fill.iter().enumerate() {
        out[8 + 8 * i..16 + 8 * i].copy_from_slice(&f.to_ne_bytes());
    }
    out
}

fn seq_of(buf: &[u8; PAYLOAD_BYTES]) -> u64 {
    let mut s = [0u8; 8];
    s.copy_from_slice(&buf[..8]);
    u64::from_ne_bytes(s)
}

fn uds_measure(args: &Args, total: u64, hist: &mut Histogram<u64>) -> Result<Duration, BoxError> {
    let dir = std::env::temp_dir().join(unique_prefix("asv-pingpong"));
    std::fs::create_dir(&dir)?;
    let path = dir.join("sock");
    let result = (|| -> Result<Duration, BoxError> {
        let listener = UnixListener::bind(&path)?;
        let child = spawn_peer(args, ("--echo-socket", path.as_os_str()))?;
        let mut run = || -> Result<Duration, BoxError> {
            let (mut stream, _) = listener.accept()?;
            stream.set_read_timeout(Some(PEER_TIMEOUT))?;
            let mut buf = [0u8; PAYLOAD_BYTES];
            let elapsed = timed_round_trips(args, total, hist, |seq| {
                stream.write_all(&as_bytes(&ping(seq)))?;
                stream.read_exact(&mut buf)?;
                Ok(seq_of(&buf))
            })?;
            stream.write_all(&as_bytes(&ping(QUIT)))?;
            Ok(elapsed)
        };
        let result = run();
        finish_peer(child, result.is_ok())?;
        result
    })();
    let _ = std::fs::remove_dir_all(&dir);
    result
}

fn uds_echo(path: &std::path::Path) -> Result<(), BoxError> {
    let mut stream = UnixStream::connect(path)?;
    stream.set_read_timeout(Some(PEER_TIMEOUT))?;
    let mut buf = [0u8; PAYLOAD_BYTES];
    loop {
        stream.read_exact(&mut buf)?;
        if seq_of(&buf) == QUIT {
            return Ok(());
        }
        stream.write_all(&buf)?;
    }
}

fn report(args: &Args, elapsed: Duration, hist: &Histogram<u64>) {
    let us = |q: f64| hist.value_at_quantile(q) as f64 / 1000.0;
    let rate = args.round_trips as f64 / elapsed.as_secs_f64();
    let (p50, p90, p99, p999, max) = (
        us(0.5),
        us(0.9),
        us(0.99),
        us(0.999),
        hist.max() as f64 / 1000.0,
    );
    if args.json {
        println!(
            "{{\"transport\":\"{}\",\"round_trips\":{},\"warmup\":{},\"payload_bytes\":{},\
             \"elapsed_s\":{:.6},\"round_trips_per_s\":{:.1},\"rtt_us\":{{\"p50\":{:.3},\
             \"p90\":{:.3},\"p99\":{:.3},\"p999\":{:.3},\"max\":{:.3}}}}}",
            args.transport.name(),
            args.round_trips,
            args.warmup,
            PAYLOAD_BYTES,
            elapsed.as_secs_f64(),
            rate,
            p50,
            p90,
            p99,
            p999,
            max
        );
    } else {
        println!(
            "{}: {} round trips of {} B in {:.3} s = {:.0} round trips/s",
            args.transport.name(),
            args.round_trips,
            PAYLOAD_BYTES,
            elapsed.as_secs_f64(),
            rate
        );
        println!("RTT µs: p50 {p50:.2}  p90 {p90:.2}  p99 {p99:.2}  p99.9 {p999:.2}  max {max:.2}");
    }
}
