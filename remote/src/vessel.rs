//! The vessel side: the run's samples out to zenoh, the shore's checked commands and ready
//! samples into the loop, and the two queryables (scenario, history).
//!
//! Two threads, each with its own iceoryx2 node: "up" blocks in iceoryx2's waits and puts
//! on zenoh (and answers queries between batches, so the history it keeps needs no lock);
//! "down" blocks on the inbound queue and publishes into iceoryx2.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender};
use std::time::Instant;

use asv_ipc::samples::{
    AppliedSample, CommandSample, ControlSample, ReadySample, ReferenceSample, StateSample,
};
use asv_ipc::spec::{CONTROL, REFERENCE, REFERENCE_HISTORY, STATE};
use asv_ipc::{IpcError, ReceiverOptions};
use zenoh::handlers::{RingChannel, RingChannelHandler};
use zenoh::query::{Query, Queryable};
use zenoh::Wait;

use crate::counts::Counts;
use crate::guard::{Guard, LoopView};
use crate::keys::Keys;
use crate::link::{self, Inbound, Inbox, Topic};
use crate::swaps;
use crate::wire::{self, encode};
use crate::{stopping, BridgeError, POLL};

/// Control samples the history keeps (the CONTROL service's own history).
pub const CONTROL_HISTORY: usize = 16;
/// Inbound commands and ready samples queued for the down thread: a burst of a thousand
/// is counted as a flood rather than dropped unread.
pub const INBOX: usize = 2048;

/// What the vessel side needs besides its zenoh config.
#[derive(Debug, Clone)]
pub struct VesselOptions {
    pub keys: Keys,
    /// iceoryx2 run prefix on this host (usually the run id).
    pub prefix: String,
    /// The scenario file's text, for the `scenario` queryable.
    pub scenario: String,
}

/// Runs the vessel side until a signal, or [`FINAL_LINGER`](crate::FINAL_LINGER) after the
/// final state; each thread sends on `ready` once its ports are open.
pub fn run(
    config: zenoh::Config,
    opts: &VesselOptions,
    ready: SyncSender<()>,
) -> Result<Counts, BridgeError> {
    let session = zenoh::open(config)
        .wait()
        .map_err(|e| BridgeError::zenoh("opening the session".into(), e))?;
    let view = LoopView::default();
    let stop = AtomicBool::new(false);
    let (inbox, rx) = Inbox::new(INBOX, wire::wire_len::<CommandSample>());
    let _subs = (
        inbox.subscribe(&session, &opts.keys.command, Topic::Command)?,
        inbox.subscribe(&session, &opts.keys.ready, Topic::Ready)?,
    );
    let up_open = AtomicBool::new(false);
    let (view, stop, up_open, session_ref) = (&view, &stop, &up_open, &session);
    let threads = std::thread::scope(|s| {
        let (up_ready, swap_ready) = (ready.clone(), ready.clone());
        let up = s.spawn(move || {
            let r = up(session_ref, opts, view, stop, up_ready, up_open);
            stopping(stop, r)
        });
        let down = s.spawn(move || stopping(stop, down(opts, view, rx, stop, ready, up_open)));
        let swap = s.spawn(move || {
            let (p, k) = (&opts.prefix, &opts.keys);
            stopping(
                stop,
                swaps::vessel(session_ref, p, k, view, stop, swap_ready),
            )
        });
        [up.join(), down.join(), swap.join()]
    });
    inbox.finish(session, Counts::default(), threads)
}

/// What the `history` queryable replies with.
#[derive(Debug, Default)]
struct History {
    references: VecDeque<ReferenceSample>,
    controls: VecDeque<ControlSample>,
}

impl History {
    fn keep<T>(q: &mut VecDeque<T>, cap: usize, v: T) {
        if q.len() == cap {
            q.pop_front();
        }
        q.push_back(v);
    }
}

/// The iceoryx2 → zenoh thread.
fn up(
    session: &zenoh::Session,
    opts: &VesselOptions,
    view: &LoopView,
    stop: &AtomicBool,
    ready: SyncSender<()>,
    open: &AtomicBool,
) -> Result<Counts, BridgeError> {
    let ipc = asv_ipc::Session::open(&opts.prefix, "bridge-vessel-up")?;
    let inputs = UpInputs::open(&ipc)?;
    let k = &opts.keys;
    let outputs = UpOutputs::declare(session, k)?;
    let queries = Queries::declare(session, k)?;
    let _ = ready.send(());
    open.store(true, Ordering::Release);
    let mut up = Up::default();
    while crate::keep_going(stop, up.final_at) {
        let deadline = asv_ipc::monotonic_ns() + POLL.as_nanos() as u64;
        match inputs.wait(deadline) {
            Ok(_) => {}
            Err(IpcError::TerminationRequested) => break,
            Err(e) => return Err(e.into()),
        }
        up.forward(&inputs, &outputs, k.tag, view)?;
        queries.answer(k, &opts.scenario, &up.history);
    }
    Ok(up.counts)
}

/// The loop's services the up thread reads.
struct UpInputs {
    states: asv_ipc::Receiver<StateSample>,
    refs: asv_ipc::Receiver<ReferenceSample>,
    controls: asv_ipc::Receiver<ControlSample>,
    commands: asv_ipc::Receiver<CommandSample>,
    applied: asv_ipc::Receiver<AppliedSample>,
}

impl UpInputs {
    /// Connects to the loop's services with the history a late controller asks for: the
    /// state the plant waits on, the references already published, the run control so far;
    /// and, for a remote standby that takes over from the vessel's own controller, what it
    /// commands and what the plant applies, as a local standby watches them.
    fn open(ipc: &asv_ipc::Session) -> Result<Self, BridgeError> {
        let opt = |buffer, history| ReceiverOptions {
            buffer_size: Some(buffer),
            history,
        };
        let states = ipc.receiver_on::<StateSample>(&STATE, opt(asv_ipc::RECORDER_BUFFER, 1))?;
        let refs = ipc.receiver_on::<ReferenceSample>(
            &REFERENCE,
            opt(2 * REFERENCE_HISTORY, REFERENCE_HISTORY),
        )?;
        let controls = ipc.receiver_on::<ControlSample>(&CONTROL, opt(64, CONTROL_HISTORY))?;
        let commands = ipc.receiver_with_buffer::<CommandSample>(asv_ipc::RECORDER_BUFFER)?;
        let applied = ipc.receiver_with_buffer::<AppliedSample>(asv_ipc::RECORDER_BUFFER)?;
        Ok(Self {
            states,
            refs,
            controls,
            commands,
            applied,
        })
    }

    /// Blocks until any of them has a sample, or `deadline`.
    fn wait(&self, deadline: u64) -> Result<bool, IpcError> {
        asv_ipc::wait_any(
            &[
                &self.states,
                &self.refs,
                &self.controls,
                &self.commands,
                &self.applied,
            ],
            deadline,
        )
    }
}

/// The zenoh publishers the up thread puts each kind of sample on.
struct UpOutputs {
    state: zenoh::pubsub::Publisher<'static>,
    reference: zenoh::pubsub::Publisher<'static>,
    control: zenoh::pubsub::Publisher<'static>,
    command: zenoh::pubsub::Publisher<'static>,
    applied: zenoh::pubsub::Publisher<'static>,
}

impl UpOutputs {
    /// Declares them on the run's keys.
    fn declare(session: &zenoh::Session, k: &Keys) -> Result<Self, BridgeError> {
        let (state, reference, control) = (
            link::publisher(session, &k.state)?,
            link::publisher(session, &k.reference)?,
            link::publisher(session, &k.control)?,
        );
        let (command, applied) = (
            link::publisher(session, &k.onboard_command)?,
            link::publisher(session, &k.applied)?,
        );
        Ok(Self {
            state,
            reference,
            control,
            command,
            applied,
        })
    }
}

/// What the up thread keeps between batches.
#[derive(Default)]
struct Up {
    history: History,
    counts: Counts,
    /// When the final state went out (the thread lingers a little after it).
    final_at: Option<Instant>,
}

impl Up {
    /// Forwards one batch, run control and references before the states of the same batch:
    /// a controller that holds state k must already have ref k (and a switch named for tick
    /// k). A failed put fails the thread after the batch.
    fn forward(
        &mut self,
        inputs: &UpInputs,
        outputs: &UpOutputs,
        tag: u64,
        view: &LoopView,
    ) -> Result<(), BridgeError> {
        let (history, counts, final_at) = (&mut self.history, &mut self.counts, &mut self.final_at);
        let mut failed = None;
        let mut put = |p: &zenoh::pubsub::Publisher<'_>, bytes| {
            if let Err(e) = link::put(p, bytes) {
                failed.get_or_insert(e);
            }
        };
        inputs.controls.drain(&mut |c| {
            put(&outputs.control, encode(tag, &c));
            counts.forwarded.control += 1;
            History::keep(&mut history.controls, CONTROL_HISTORY, c);
        })?;
        inputs.refs.drain(&mut |r| {
            put(&outputs.reference, encode(tag, &r));
            counts.forwarded.reference += 1;
            History::keep(&mut history.references, REFERENCE_HISTORY, r);
        })?;
        inputs.commands.drain(&mut |c| {
            // A remote controller's own commands went the other way already.
            if !view.is_granted(c.epoch) {
                put(&outputs.command, encode(tag, &c));
                counts.forwarded.onboard_command += 1;
            }
        })?;
        inputs.applied.drain(&mut |a| {
            put(&outputs.applied, encode(tag, &a));
            counts.forwarded.applied += 1;
        })?;
        inputs.states.drain(&mut |s| {
            put(&outputs.state, encode(tag, &s));
            counts.forwarded.state += 1;
            view.saw_state(s.k, s.active_epoch);
            if s.is_final() {
                final_at.get_or_insert_with(Instant::now);
            }
        })?;
        match failed {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

/// The two queryables, read between batches by the up thread. Ring handlers: a burst of
/// queries drops the oldest instead of blocking zenoh's receive task (and the commands).
struct Queries {
    scenario: Queryable<RingChannelHandler<Query>>,
    history: Queryable<RingChannelHandler<Query>>,
}

impl Queries {
    fn declare(session: &zenoh::Session, keys: &Keys) -> Result<Self, BridgeError> {
        let declare = |key: &str| {
            session
                .declare_queryable(key.to_owned())
                .complete(true)
                .with(RingChannel::new(4))
                .wait()
                .map_err(|e| BridgeError::zenoh(format!("declaring queryable {key}"), e))
        };
        Ok(Self {
            scenario: declare(&keys.scenario)?,
            history: declare(&keys.history)?,
        })
    }

    /// Replies to every pending query; a reply that fails (the querier left) is dropped.
    fn answer(&self, keys: &Keys, scenario: &str, history: &History) {
        while let Ok(Some(q)) = self.scenario.try_recv() {
            let _ = q.reply(keys.scenario.clone(), scenario.to_owned()).wait();
        }
        while let Ok(Some(q)) = self.history.try_recv() {
            for r in &history.references {
                let _ = q.reply(keys.reference.clone(), encode(keys.tag, r)).wait();
            }
            for c in &history.controls {
                let _ = q.reply(keys.control.clone(), encode(keys.tag, c)).wait();
            }
        }
    }
}

/// The zenoh → iceoryx2 thread: every inbound message checked, the good ones published.
fn down(
    opts: &VesselOptions,
    view: &LoopView,
    rx: Receiver<Inbound>,
    stop: &AtomicBool,
    ready: SyncSender<()>,
    up_open: &AtomicBool,
) -> Result<Counts, BridgeError> {
    let ipc = asv_ipc::Session::open(&opts.prefix, "bridge-vessel-down")?;
    let commands = ipc.sender::<CommandSample>()?;
    let readies = ipc.sender::<ReadySample>()?;
    let _ = ready.send(());
    // The supervisor starts tick 0 once the bridge, too, says it is ready: both threads'
    // ports open, the listener up.
    let mut announced = false;
    let mut guard = Guard::new(opts.keys.tag, view, Instant::now());
    let mut counts = Counts::default();
    while crate::keep_going(stop, None) {
        if !announced && up_open.load(Ordering::Acquire) {
            readies.send(bridge_ready(&ipc))?;
            announced = true;
        }
        let msg = match rx.recv_timeout(POLL) {
            Ok(msg) => msg,
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        let bytes = msg.payload.to_bytes();
        let verdict = match msg.topic {
            Topic::Command => {
                counts.received.command += 1;
                guard.command(msg.at, &bytes).map(|c| {
                    counts.forwarded.command += 1;
                    commands.send(c)
                })
            }
            Topic::Ready => {
                counts.received.ready += 1;
                guard.ready(msg.at, &bytes).map(|r| {
                    counts.forwarded.ready += 1;
                    readies.send(r)
                })
            }
            _ => continue,
        };
        match verdict {
            Ok(sent) => sent?,
            Err(refusal) => {
                counts.refused.count(&refusal);
                tracing::debug!(topic = ?msg.topic, %refusal, "refused");
            }
        }
    }
    Ok(counts)
}

/// The bridge's "ready" for the supervisor (`ReadySample::BRIDGE`).
fn bridge_ready(ipc: &asv_ipc::Session) -> ReadySample {
    let (t_join_ns, t_node_ns) = ipc.joined_ns();
    ReadySample {
        process: ReadySample::BRIDGE,
        pid: std::process::id(),
        t_join_ns,
        t_node_ns,
        t_ports_ns: asv_ipc::monotonic_ns(),
        ..ReadySample::default()
    }
}
