//! The Zenoh baseline of `asv bench --remote`: a ping-pong over the very link the bridge
//! uses (TCP, the same config, express real-time publishers that block rather than drop),
//! with the loop's payloads: a state's message (96 bytes) out, a command's (280 bytes) back.
//!
//! `asv-bridge pingpong` starts `asv-bridge pong` as a second process, as the vessel and
//! the shore are two, connects to it, and times `round_trips` round trips: back to back, or
//! one every `period` (paced, as the loop's tick). The pong answers from its subscriber's
//! callback, as zenoh's own `z_pong` example does.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use asv_ipc::samples::{CommandSample, StateSample};
use serde::Serialize;
use zenoh::Wait;

use crate::config::{zenoh_config, Role};
use crate::link;
use crate::wire;
use crate::BridgeError;

/// The ping key (ping → pong) and the pong key (pong → ping).
pub const PING_KEY: &str = "asv/bench/ping";
pub const PONG_KEY: &str = "asv/bench/pong";
/// How long one round trip may take before the ping-pong is given up.
pub const ROUND_TRIP_LIMIT: Duration = Duration::from_secs(2);
/// Round trips before the timed ones: the session's routes and TCP's window settle.
pub const WARM_UP: u64 = 100;

/// What was measured; the line `asv bench` reads (`asv-pingpong --json`'s keys).
#[derive(Debug, Clone, Serialize)]
pub struct PingPongReport {
    pub transport: &'static str,
    pub payload_bytes: [usize; 2],
    pub round_trips: u64,
    pub round_trips_per_s: f64,
    pub rtt_us: Percentiles,
}

/// Round-trip time percentiles, µs.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Percentiles {
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

impl Percentiles {
    /// Of `ns` (sorted in place); zeros when empty.
    pub fn of(ns: &mut [u64]) -> Self {
        ns.sort_unstable();
        let at = |q: f64| -> f64 {
            if ns.is_empty() {
                return 0.0;
            }
            let i = ((q * ns.len() as f64).ceil() as usize).clamp(1, ns.len()) - 1;
            ns[i] as f64 / 1_000.0
        };
        Self {
            p50: at(0.50),
            p90: at(0.90),
            p99: at(0.99),
            p999: at(0.999),
            max: at(1.0),
        }
    }
}

/// The pong: answers every ping with a command-sized message until a signal.
pub fn pong(listen: SocketAddr, ready: impl FnOnce()) -> Result<(), BridgeError> {
    let config = zenoh_config(Role::Vessel { listen }, None)
        .map_err(|e| BridgeError::zenoh("the pong's config".into(), e))?;
    let session = zenoh::open(config)
        .wait()
        .map_err(|e| BridgeError::zenoh("opening the pong's session".into(), e))?;
    let reply = link::publisher(&session, PONG_KEY)?;
    let answer = wire::encode(0, &CommandSample::default());
    let _sub = session
        .declare_subscriber(PING_KEY)
        .callback(move |_| {
            let _ = reply.put(answer.clone()).wait();
        })
        .wait()
        .map_err(|e| BridgeError::zenoh(format!("subscribing to {PING_KEY}"), e))?;
    ready();
    while !asv_ipc::termination_requested() {
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = session.close().wait();
    Ok(())
}

/// The ping: `round_trips` round trips to the pong at `connect`, one every `period` (or
/// back to back).
pub fn ping(
    connect: SocketAddr,
    round_trips: u64,
    period: Option<Duration>,
) -> Result<PingPongReport, BridgeError> {
    let config = zenoh_config(Role::Shore { connect }, None)
        .map_err(|e| BridgeError::zenoh("the ping's config".into(), e))?;
    let session = crate::shore::connect(config, &format!("tcp/{connect}"))?;
    let out = link::publisher(&session, PING_KEY)?;
    let back = session
        .declare_subscriber(PONG_KEY)
        .wait()
        .map_err(|e| BridgeError::zenoh(format!("subscribing to {PONG_KEY}"), e))?;
    let message = wire::encode(0, &StateSample::default());
    let lost = || BridgeError::Query {
        what: "ping-pong".into(),
        reason: format!("no pong within {ROUND_TRIP_LIMIT:?} (is the pong running?)"),
    };
    // Until the pong's subscription reached us, pings go nowhere: repeat the first.
    let settle = Instant::now() + Duration::from_secs(10);
    loop {
        link::put(&out, message.clone())?;
        if back
            .recv_timeout(Duration::from_millis(100))
            .ok()
            .flatten()
            .is_some()
        {
            break;
        }
        if Instant::now() > settle {
            return Err(lost());
        }
    }
    // The pongs of the repeated first pings, still on their way: not a later round trip's.
    std::thread::sleep(Duration::from_millis(200));
    while back.try_recv().ok().flatten().is_some() {}
    let mut rtt = Vec::with_capacity(round_trips as usize);
    let started = Instant::now();
    let mut timed_from = started;
    for i in 0..WARM_UP + round_trips {
        if i == WARM_UP {
            timed_from = Instant::now();
        }
        if let Some(p) = period {
            let due = started + p * (i as u32 + 1);
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
        }
        let t = Instant::now();
        link::put(&out, message.clone())?;
        back.recv_timeout(ROUND_TRIP_LIMIT)
            .ok()
            .flatten()
            .ok_or_else(lost)?;
        if i >= WARM_UP {
            rtt.push(t.elapsed().as_nanos() as u64);
        }
    }
    let wall = timed_from.elapsed().as_secs_f64().max(1e-9);
    let _ = session.close().wait();
    Ok(PingPongReport {
        transport: "zenoh-tcp",
        payload_bytes: [
            wire::wire_len::<StateSample>(),
            wire::wire_len::<CommandSample>(),
        ],
        round_trips,
        round_trips_per_s: round_trips as f64 / wall,
        rtt_us: Percentiles::of(&mut rtt),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_nearest_rank() {
        let mut v: Vec<u64> = (1..=1000).map(|i| i * 1_000).collect();
        let p = Percentiles::of(&mut v);
        assert_eq!(
            (p.p50, p.p90, p.p99, p.p999, p.max),
            (500.0, 900.0, 990.0, 999.0, 1000.0)
        );
        let z = Percentiles::of(&mut []);
        assert_eq!(z.max, 0.0);
    }
}
