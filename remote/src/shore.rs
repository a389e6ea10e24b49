//! The shore side: the vessel's samples mirrored into a run of this host (where the
//! controllers run), and their commands and ready samples carried back.
//!
//! Start-up: open the session (the vessel must answer within
//! [`CONNECT_PATIENCE`](crate::config::CONNECT_PATIENCE)), subscribe, fetch the scenario
//! and the history, publish the history, then `ready`. Samples that arrive live while the
//! history is fetched are queued and forwarded after it, less the ones it already held.

use std::sync::atomic::AtomicBool;
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender};
use std::time::{Duration, Instant};

use asv_ipc::samples::{
    AppliedSample, CommandSample, ControlSample, ReadySample, ReferenceSample, StateSample,
};
use asv_ipc::{IpcError, Sender};
use zenoh::query::{ConsolidationMode, ReplyKeyExpr};
use zenoh::Wait;

use crate::counts::Counts;
use crate::guard::LoopView;
use crate::keys::Keys;
use crate::link::{self, Inbound, Inbox, Topic};
use crate::swaps;
use crate::wire::{self, decode, encode, Refusal};
use crate::{stopping, BridgeError, POLL};

/// How long a query of the vessel may take.
pub const QUERY_TIMEOUT: Duration = Duration::from_secs(5);
/// Largest scenario text accepted from the vessel.
pub const MAX_SCENARIO_LEN: usize = 1 << 20;
/// How long the shore waits without any sample from the vessel before it gives up (a run
/// sends a state every tick; the vessel's fallback took over long before).
pub const VESSEL_SILENCE: Duration = Duration::from_secs(60);
/// Inbound queue: references come in batches of up to 512 ahead of the plant.
pub const INBOX: usize = 8192;

/// What the shore side needs besides its zenoh config.
#[derive(Debug, Clone)]
pub struct ShoreOptions {
    pub keys: Keys,
    /// iceoryx2 run prefix on this host (on one machine: not the vessel's).
    pub prefix: String,
    /// The endpoint, for messages.
    pub endpoint: String,
}

/// What the vessel held when the shore joined.
#[derive(Debug, Default)]
pub struct Replay {
    pub references: Vec<ReferenceSample>,
    pub controls: Vec<ControlSample>,
}

/// Connects; `Err(Unreachable)` when the vessel cannot be reached or refuses us.
pub fn connect(config: zenoh::Config, endpoint: &str) -> Result<zenoh::Session, BridgeError> {
    let unreachable = |reason: String| BridgeError::Unreachable {
        endpoint: endpoint.to_owned(),
        reason,
    };
    let session = zenoh::open(config)
        .wait()
        .map_err(|e| unreachable(e.to_string()))?;
    if session.info().peers_zid().wait().next().is_none() {
        let _ = session.close().wait();
        return Err(unreachable("no session with the vessel".into()));
    }
    Ok(session)
}

/// The scenario's text, from the vessel's queryable. Asked again every 100 ms until
/// [`QUERY_TIMEOUT`]: a shore that connects while the vessel starts may ask before the
/// queryable is declared, and nobody answers then.
pub fn fetch_scenario(session: &zenoh::Session, keys: &Keys) -> Result<String, BridgeError> {
    let give_up = Instant::now() + QUERY_TIMEOUT;
    loop {
        let left = give_up.saturating_duration_since(Instant::now());
        if let Some(text) = ask_scenario(session, keys, left)? {
            return Ok(text);
        }
        if left.is_zero() {
            return Err(BridgeError::Query {
                what: format!("fetching {}", keys.scenario),
                reason: format!("no reply within {} s", QUERY_TIMEOUT.as_secs()),
            });
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// One query of the scenario; `None` without a reply.
fn ask_scenario(
    session: &zenoh::Session,
    keys: &Keys,
    within: Duration,
) -> Result<Option<String>, BridgeError> {
    let what = || format!("fetching {}", keys.scenario);
    let replies = session
        .get(keys.scenario.clone())
        .timeout(within.max(Duration::from_millis(100)))
        .wait()
        .map_err(|e| BridgeError::zenoh(what(), e))?;
    while let Ok(reply) = replies.recv() {
        let Ok(sample) = reply.result() else { continue };
        let bytes = sample.payload().to_bytes();
        if bytes.len() > MAX_SCENARIO_LEN {
            return Err(BridgeError::Query {
                what: what(),
                reason: format!("larger than {MAX_SCENARIO_LEN} bytes"),
            });
        }
        return String::from_utf8(bytes.into_owned())
            .map(Some)
            .map_err(|_| BridgeError::Query {
                what: what(),
                reason: "not UTF-8".into(),
            });
    }
    Ok(None)
}

/// The references and control samples the vessel holds (replies that do not decode are
/// counted as refused and skipped).
pub fn fetch_history(
    session: &zenoh::Session,
    keys: &Keys,
    counts: &mut Counts,
) -> Result<Replay, BridgeError> {
    let replies = session
        .get(keys.history.clone())
        .accept_replies(ReplyKeyExpr::Any)
        // Every reply: many share a key, and consolidation would keep one per key.
        .consolidation(ConsolidationMode::None)
        .timeout(QUERY_TIMEOUT)
        .wait()
        .map_err(|e| BridgeError::zenoh(format!("fetching {}", keys.history), e))?;
    let mut replay = Replay::default();
    let cap = asv_ipc::spec::REFERENCE_HISTORY + crate::vessel::CONTROL_HISTORY;
    while let Ok(reply) = replies.recv() {
        let Ok(sample) = reply.result() else { continue };
        if replay.references.len() + replay.controls.len() >= cap {
            break;
        }
        let bytes = sample.payload().to_bytes();
        let key = sample.key_expr().as_str();
        let got = if key == keys.reference {
            decode(keys.tag, &bytes).map(|r| replay.references.push(r))
        } else if key == keys.control {
            decode(keys.tag, &bytes).map(|c| replay.controls.push(c))
        } else {
            continue;
        };
        if let Err(r) = got {
            counts.refused.count(&r);
        }
    }
    replay.references.sort_by_key(|r| r.k);
    Ok(replay)
}

/// Runs the shore side on an open `session`; `ready` is sent once every port is open and
/// the history is published.
pub fn run(
    session: zenoh::Session,
    opts: &ShoreOptions,
    ready: SyncSender<()>,
) -> Result<Counts, BridgeError> {
    // The longest sample the vessel sends: its controllers' commands.
    let (inbox, rx) = Inbox::new(INBOX, wire::wire_len::<CommandSample>());
    let k = &opts.keys;
    let _subs = (
        inbox.subscribe(&session, &k.state, Topic::State)?,
        inbox.subscribe(&session, &k.reference, Topic::Reference)?,
        inbox.subscribe(&session, &k.control, Topic::Control)?,
        inbox.subscribe(&session, &k.onboard_command, Topic::OnboardCommand)?,
        inbox.subscribe(&session, &k.applied, Topic::Applied)?,
    );
    let mut counts = Counts::default();
    let replay = fetch_history(&session, k, &mut counts)?;
    let stop = AtomicBool::new(false);
    // Epochs granted to this host's controllers, from the join replies that came back.
    let view = LoopView::default();
    let threads = std::thread::scope(|s| {
        let (up_ready, swap_ready) = (ready.clone(), ready.clone());
        let up = s.spawn(|| stopping(&stop, up(&session, opts, &view, &stop, up_ready)));
        let down = s.spawn(|| stopping(&stop, down(opts, replay, rx, &stop, ready)));
        let swap = s.spawn(|| {
            let (p, k) = (&opts.prefix, &opts.keys);
            stopping(
                &stop,
                swaps::shore(&session, p, k, &view, &stop, swap_ready),
            )
        });
        [up.join(), down.join(), swap.join()]
    });
    inbox.finish(session, counts, threads)
}

/// The iceoryx2 → zenoh thread: the local controllers' commands and ready samples.
fn up(
    session: &zenoh::Session,
    opts: &ShoreOptions,
    view: &LoopView,
    stop: &AtomicBool,
    ready: SyncSender<()>,
) -> Result<Counts, BridgeError> {
    let ipc = asv_ipc::Session::open(&opts.prefix, "bridge-shore-up")?;
    let commands = ipc.receiver_with_buffer::<CommandSample>(asv_ipc::RECORDER_BUFFER)?;
    let readies =
        ipc.receiver_with_buffer::<ReadySample>(asv_ipc::spec::READY.subscriber_max_buffer_size)?;
    let (p_cmd, p_ready) = (
        link::publisher(session, &opts.keys.command)?,
        link::publisher(session, &opts.keys.ready)?,
    );
    let _ = ready.send(());
    let tag = opts.keys.tag;
    let mut counts = Counts::default();
    let mut failed = None;
    while crate::keep_going(stop, None) {
        let deadline = asv_ipc::monotonic_ns() + POLL.as_nanos() as u64;
        match asv_ipc::wait_any(&[&commands, &readies], deadline) {
            Ok(_) => {}
            Err(IpcError::TerminationRequested) => break,
            Err(e) => return Err(e.into()),
        }
        commands.drain(&mut |c| {
            // Only this host's controllers' commands: the vessel's own come the other way.
            if !view.is_granted(c.epoch) {
                return;
            }
            counts.forwarded.command += 1;
            if let Err(e) = link::put(&p_cmd, encode(tag, &c)) {
                failed.get_or_insert(e);
            }
        })?;
        readies.drain(&mut |r| {
            if !view.is_granted(r.epoch) {
                return;
            }
            counts.forwarded.ready += 1;
            if let Err(e) = link::put(&p_ready, encode(tag, &r)) {
                failed.get_or_insert(e);
            }
        })?;
        if let Some(e) = failed.take() {
            return Err(e);
        }
    }
    Ok(counts)
}

/// Which live samples the history already delivered.
#[derive(Debug, Default)]
struct Dedup {
    /// Newest reference published (live ones at or below it came with the history).
    newest_reference: Option<u64>,
    /// Replayed control samples not yet seen live: each hides one identical live one.
    replayed_controls: Vec<ControlSample>,
}

impl Dedup {
    fn after(replay: &Replay) -> Self {
        Self {
            newest_reference: replay.references.last().map(|r| r.k),
            replayed_controls: replay.controls.clone(),
        }
    }

    /// Whether a live reference of tick `k` is new (references only move forward).
    fn reference(&mut self, k: u64) -> bool {
        let new = self.newest_reference.is_none_or(|n| k > n);
        if new {
            self.newest_reference = Some(k);
        }
        new
    }

    /// Whether a live control sample is new, not one the history held.
    fn control(&mut self, c: &ControlSample) -> bool {
        match self.replayed_controls.iter().position(|x| x == c) {
            Some(i) => {
                self.replayed_controls.swap_remove(i);
                false
            }
            None => true,
        }
    }
}

/// The local publishers of what the vessel's run publishes, opened as the run's own
/// processes open them (the plant's `sender::<StateSample>()`, ...).
struct Mirror {
    states: Sender<StateSample>,
    references: Sender<ReferenceSample>,
    controls: Sender<ControlSample>,
    commands: Sender<CommandSample>,
    applied: Sender<AppliedSample>,
    dedup: Dedup,
}

impl Mirror {
    /// Connects subscribers that came since the last sample (a controller started after
    /// the history was published gets it now, not at the next live sample).
    fn refresh(&self) -> Result<(), IpcError> {
        self.states.update_connections()?;
        self.references.update_connections()?;
        self.controls.update_connections()?;
        self.commands.update_connections()?;
        self.applied.update_connections()
    }

    /// Publishes one inbound message; `Ok(Some(state))` when it was a state.
    fn forward(
        &mut self,
        tag: u64,
        msg: &Inbound,
        counts: &mut Counts,
    ) -> Result<Result<Option<StateSample>, Refusal>, IpcError> {
        let bytes = msg.payload.to_bytes();
        match msg.topic {
            Topic::State => {
                counts.received.state += 1;
                let s = match decode::<StateSample>(tag, &bytes) {
                    Ok(s) => s,
                    Err(e) => return Ok(Err(e)),
                };
                self.states.send(s)?;
                counts.forwarded.state += 1;
                Ok(Ok(Some(s)))
            }
            Topic::Reference => {
                counts.received.reference += 1;
                let r = match decode::<ReferenceSample>(tag, &bytes) {
                    Ok(r) => r,
                    Err(e) => return Ok(Err(e)),
                };
                if self.dedup.reference(r.k) {
                    self.references.send(r)?;
                    counts.forwarded.reference += 1;
                }
                Ok(Ok(None))
            }
            Topic::Control => {
                counts.received.control += 1;
                let c = match decode::<ControlSample>(tag, &bytes) {
                    Ok(c) => c,
                    Err(e) => return Ok(Err(e)),
                };
                if self.dedup.control(&c) {
                    self.controls.send(c)?;
                    counts.forwarded.control += 1;
                }
                Ok(Ok(None))
            }
            Topic::OnboardCommand => {
                counts.received.onboard_command += 1;
                let c = match decode::<CommandSample>(tag, &bytes) {
                    Ok(c) => c,
                    Err(e) => return Ok(Err(e)),
                };
                self.commands.send(c)?;
                counts.forwarded.onboard_command += 1;
                Ok(Ok(None))
            }
            Topic::Applied => {
                counts.received.applied += 1;
                let a = match decode::<AppliedSample>(tag, &bytes) {
                    Ok(a) => a,
                    Err(e) => return Ok(Err(e)),
                };
                self.applied.send(a)?;
                counts.forwarded.applied += 1;
                Ok(Ok(None))
            }
            Topic::Command | Topic::Ready => Ok(Ok(None)),
        }
    }
}

/// The zenoh → iceoryx2 thread: the history first, then every live sample.
fn down(
    opts: &ShoreOptions,
    replay: Replay,
    rx: Receiver<Inbound>,
    stop: &AtomicBool,
    ready: SyncSender<()>,
) -> Result<Counts, BridgeError> {
    let ipc = asv_ipc::Session::open(&opts.prefix, "bridge-shore-down")?;
    let mut mirror = Mirror {
        states: ipc.sender::<StateSample>()?,
        references: ipc.sender::<ReferenceSample>()?,
        controls: ipc.sender::<ControlSample>()?,
        commands: ipc.sender::<CommandSample>()?,
        applied: ipc.sender::<AppliedSample>()?,
        dedup: Dedup::after(&replay),
    };
    let mut counts = Counts::default();
    for r in &replay.references {
        mirror.references.send(*r)?;
        counts.forwarded.reference += 1;
    }
    for c in &replay.controls {
        mirror.controls.send(*c)?;
        counts.forwarded.control += 1;
    }
    let _ = ready.send(());
    let mut final_at: Option<Instant> = None;
    let mut last_refresh = Instant::now();
    let mut last_heard = Instant::now();
    while crate::keep_going(stop, final_at) {
        if last_refresh.elapsed() >= POLL {
            mirror.refresh()?;
            last_refresh = Instant::now();
        }
        let msg = match rx.recv_timeout(POLL) {
            Ok(msg) => msg,
            Err(RecvTimeoutError::Timeout) if last_heard.elapsed() > VESSEL_SILENCE => {
                return Err(BridgeError::Query {
                    what: "the vessel".into(),
                    reason: format!(
                        "nothing from it for {} s: the link is down or the run is gone",
                        VESSEL_SILENCE.as_secs()
                    ),
                });
            }
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        last_heard = msg.at;
        match mirror.forward(opts.keys.tag, &msg, &mut counts)? {
            Ok(Some(s)) if s.is_final() => {
                if final_at.is_none() {
                    // For `asv join`: the run is over, its controllers leave for good.
                    crate::say("final");
                }
                final_at.get_or_insert_with(Instant::now);
            }
            Ok(_) => {}
            Err(refusal) => {
                counts.refused.count(&refusal);
                tracing::debug!(topic = ?msg.topic, %refusal, "refused");
            }
        }
    }
    Ok(counts)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn live_samples_the_history_held_are_forwarded_once() {
        let replay = Replay {
            references: (0..5)
                .map(|k| ReferenceSample {
                    k,
                    ..Default::default()
                })
                .collect(),
            controls: vec![ControlSample::start(1)],
        };
        let mut d = Dedup::after(&replay);
        assert!(!d.reference(3));
        assert!(!d.reference(4));
        assert!(d.reference(5));
        assert!(!d.reference(5));
        assert!(!d.control(&ControlSample::start(1)), "held by the history");
        assert!(d.control(&ControlSample::start(1)), "a second one is live");
        assert!(d.control(&ControlSample::stop(9)));
        let mut empty = Dedup::after(&Replay::default());
        assert!(empty.reference(0));
        assert!(empty.control(&ControlSample::stop(0)));
    }
}
