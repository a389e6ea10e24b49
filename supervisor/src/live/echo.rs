//! Watching a running session's samples from another terminal (`asv echo`), as `ros2 topic
//! echo` and `ros2 topic hz` do: a tap on one of the loop's services (one of the slots kept
//! for taps, docs/protocol.md), polled, never published on. A tap that falls behind loses its
//! own oldest samples, never the run's, so the loop is not slowed or disturbed.

use std::time::{Duration, Instant};

use asv_ipc::samples::{AppliedSample, CommandSample, ReferenceSample, StateSample};
use asv_ipc::{Poller, Session};
use serde_json::{json, Value};

/// The samples a tap keeps between two looks (a few seconds of the run).
const TAP_BUFFER: usize = 512;
/// How often the tap looks: well below the 10 ms tick.
const POLL: Duration = Duration::from_millis(2);

/// A service of the loop that `asv echo` can watch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Topic {
    /// The plant's `state_k`: η, ν.
    State,
    /// The reference's `ref_k`: η_ref and its derivatives.
    Reference,
    /// Every controller instance's `cmd_k` (shadows' too): τ, its gains, its law.
    Command,
    /// What the plant applied over tick k, and why.
    Applied,
    /// The loop's latencies of tick k, from the applied sample's timestamps.
    Timing,
}

/// What to print, and until when.
#[derive(Debug, Clone, Copy)]
pub struct EchoOptions {
    /// The service.
    pub topic: Topic,
    /// Stop after this many samples.
    pub count: Option<u64>,
    /// Print the rate once a second instead of the samples.
    pub hz: bool,
}

enum Tap {
    State(Poller<StateSample>),
    Reference(Poller<ReferenceSample>),
    Command(Poller<CommandSample>),
    Applied(Poller<AppliedSample>),
}

/// Why the watch ended.
#[derive(Debug, PartialEq, Eq)]
pub enum Ended {
    /// The run's final state came (or `--count` samples were printed).
    Done,
    /// The session is gone.
    Gone,
    /// SIGINT or SIGTERM.
    Interrupted,
}

/// Watches `topic` of run `prefix` while `live()` holds, handing each sample (as a JSON
/// object) to `print`, or with `hz` the rate once a second.
pub fn echo(
    prefix: &str,
    opts: EchoOptions,
    live: &dyn Fn() -> bool,
    print: &mut dyn FnMut(Value),
) -> anyhow::Result<Ended> {
    let session = Session::open(prefix, &format!("echo{}", std::process::id()))?;
    let tap = match opts.topic {
        Topic::State => Tap::State(session.poller(TAP_BUFFER)?),
        Topic::Reference => Tap::Reference(session.poller(TAP_BUFFER)?),
        Topic::Command => Tap::Command(session.poller(TAP_BUFFER)?),
        Topic::Applied | Topic::Timing => Tap::Applied(session.poller(TAP_BUFFER)?),
    };
    let mut rate = Rate::new();
    let mut printed = 0u64;
    let mut last_look = Instant::now();
    loop {
        let mut fin = false;
        let mut got = |v: Value, is_final: bool| {
            fin |= is_final;
            rate.sample();
            if !opts.hz {
                print(v);
            }
            printed += 1;
        };
        drain(&tap, opts.topic, &mut got)?;
        if opts.hz {
            if let Some(line) = rate.second() {
                print(line);
            }
        }
        if fin || opts.count.is_some_and(|n| printed >= n) {
            return Ok(Ended::Done);
        }
        if session.termination_requested() {
            return Ok(Ended::Interrupted);
        }
        if last_look.elapsed() > Duration::from_millis(500) {
            last_look = Instant::now();
            if !live() {
                return Ok(Ended::Gone);
            }
        }
        std::thread::sleep(POLL);
    }
}

fn drain(tap: &Tap, topic: Topic, got: &mut dyn FnMut(Value, bool)) -> anyhow::Result<()> {
    match tap {
        Tap::State(p) => p.drain(&mut |s| got(state(&s), s.is_final()))?,
        Tap::Reference(p) => p.drain(&mut |r| got(reference(&r), false))?,
        Tap::Command(p) => p.drain(&mut |c| got(command(&c), false))?,
        Tap::Applied(p) => p.drain(&mut |a| match topic {
            Topic::Timing => got(timing(&a), false),
            _ => got(applied(&a), false),
        })?,
    };
    Ok(())
}

fn state(s: &StateSample) -> Value {
    json!({"k": s.k, "eta": s.eta, "nu": s.nu, "active_epoch": s.active_epoch,
           "final": s.is_final(), "skipped": s.flags & StateSample::FLAG_SKIPPED != 0})
}

fn reference(r: &ReferenceSample) -> Value {
    json!({"k": r.k, "eta_ref": r.eta_ref, "eta_ref_dot": r.eta_ref_dot,
           "eta_ref_ddot": r.eta_ref_ddot})
}

fn command(c: &CommandSample) -> Value {
    json!({"k": c.k, "controller": format!("{}#{}", c.name.as_str().unwrap_or("?"), c.epoch),
           "tau": c.tau, "gains": c.gains})
}

fn applied(a: &AppliedSample) -> Value {
    let verdict = asv_node::wire::status_from_wire(a.status)
        .map_or("?", asv_run_folder::record::timing_csv::verdict_word);
    json!({"k": a.k, "epoch": a.epoch, "verdict": verdict, "tau": a.tau})
}

fn timing(a: &AppliedSample) -> Value {
    let applied = a.status == AppliedSample::STATUS_APPLIED;
    let state_to_cmd = applied.then(|| a.t_command_ns.saturating_sub(a.t_state_publish_ns));
    json!({"k": a.k, "wake_to_state_ns": a.t_state_publish_ns.saturating_sub(a.t_wake_ns),
           "state_to_cmd_ns": state_to_cmd})
}

/// `ros2 topic hz`'s figures: samples a second, and the spread of the periods between them.
struct Rate {
    since: Instant,
    last: Option<Instant>,
    periods: Vec<f64>,
}

impl Rate {
    fn new() -> Self {
        Self {
            since: Instant::now(),
            last: None,
            periods: Vec::with_capacity(256),
        }
    }

    fn sample(&mut self) {
        let now = Instant::now();
        if let Some(l) = self.last.replace(now) {
            if self.periods.len() < 100_000 {
                self.periods.push((now - l).as_secs_f64());
            }
        }
    }

    /// Once a second: the rate and the periods' min, max and standard deviation.
    fn second(&mut self) -> Option<Value> {
        let span = self.since.elapsed();
        if span < Duration::from_secs(1) {
            return None;
        }
        self.since = Instant::now();
        let p = std::mem::take(&mut self.periods);
        let n = p.len() as f64;
        let mean = p.iter().sum::<f64>() / n.max(1.0);
        let sd = (p.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n.max(1.0)).sqrt();
        let (min, max) = p
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(*x), b.max(*x)));
        Some(json!({
            "rate_hz": n / span.as_secs_f64(),
            "min_period_s": if p.is_empty() { None } else { Some(min) },
            "max_period_s": if p.is_empty() { None } else { Some(max) },
            "std_dev_s": sd,
            "window": p.len(),
        }))
    }
}
