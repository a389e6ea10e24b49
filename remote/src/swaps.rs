//! Swap and join requests across the link: `asv join` and `asv swap` on the shore talk to
//! the shore's own iceoryx2 swap services, exactly as they would to a local supervisor; the
//! shore carries each request to the vessel as a zenoh query on `asv/<run>/swap`, the
//! vessel hands it to its supervisor and replies with the supervisor's answer.
//!
//! Each side runs this in a thread of its own with its own iceoryx2 node: a request waits
//! up to [`ANSWER_WITHIN`] for its answer, and the samples of the loop must not wait behind
//! it. A join's successful reply grants its epoch ([`LoopView::grant`]) on both sides before
//! it is passed on: only granted epochs cross the link.

use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use asv_ipc::samples::{SwapReply, SwapRequest};
use asv_ipc::IpcError;
use zenoh::handlers::RingChannel;
use zenoh::Wait;

use crate::counts::Counts;
use crate::guard::LoopView;
use crate::keys::Keys;
use crate::wire::{decode, encode, Refusal};
use crate::{BridgeError, POLL};

/// How long the vessel waits for its supervisor's answer: a swap shadows for 20 ticks and
/// is given up on after 10 s.
pub const ANSWER_WITHIN: Duration = Duration::from_secs(15);
/// How long the shore waits for the vessel's reply.
pub const QUERY_WITHIN: Duration = Duration::from_secs(20);
/// Swap queries held at once on the vessel (a burst drops the oldest).
const QUERIES: usize = 4;

/// A reply of `status` 1 to request `id`.
pub fn refusal(id: u64, message: &str) -> SwapReply {
    let mut r = SwapReply {
        id,
        status: 1,
        ..SwapReply::default()
    };
    let n = message.len().min(r.message.len());
    r.message[..n].copy_from_slice(&message.as_bytes()[..n]);
    r.message_len = n as u32;
    r
}

/// Whether the network may ask this: joins and swaps to a joined controller, and swaps to
/// a built-in law; never a program or a scenario file of the vessel's host.
pub fn allowed_from_network(r: &SwapRequest) -> Result<(), Refusal> {
    match r.mode {
        SwapRequest::START if r.bin_len != 0 || r.scenario_len != 0 => Err(Refusal::Unsafe),
        _ => Ok(()),
    }
}

/// The vessel's swap thread: answers each query with its supervisor's reply.
pub fn vessel(
    session: &zenoh::Session,
    prefix: &str,
    keys: &Keys,
    view: &LoopView,
    stop: &AtomicBool,
    ready: std::sync::mpsc::SyncSender<()>,
) -> Result<Counts, BridgeError> {
    let ipc = asv_ipc::Session::open(prefix, "bridge-vessel-swap")?;
    let requests = ipc.sender::<SwapRequest>()?;
    let replies = ipc.receiver::<SwapReply>()?;
    let queryable = session
        .declare_queryable(keys.swap.clone())
        .complete(true)
        .with(RingChannel::new(QUERIES))
        .wait()
        .map_err(|e| BridgeError::zenoh(format!("declaring queryable {}", keys.swap), e))?;
    let _ = ready.send(());
    let mut counts = Counts::default();
    while crate::keep_going(stop, None) {
        let query = match queryable.recv_timeout(POLL) {
            Ok(Some(q)) => q,
            Ok(None) => continue,
            Err(_) => break,
        };
        counts.received.swap += 1;
        let bytes = query.payload().map(|p| p.to_bytes().into_owned());
        let request = decode::<SwapRequest>(keys.tag, bytes.as_deref().unwrap_or(&[]))
            .and_then(|r| allowed_from_network(&r).map(|()| r));
        let request = match request {
            Ok(r) => r,
            Err(why) => {
                counts.refused.count(&why);
                tracing::debug!(%why, "swap query refused");
                continue;
            }
        };
        requests.send(request)?;
        let reply = match answer(&replies, request.id, stop)? {
            Some(r) => r,
            None => refusal(request.id, "the vessel's supervisor did not answer"),
        };
        if request.mode == SwapRequest::JOIN && reply.status == 0 {
            view.grant(reply.epoch);
        }
        let _ = query
            .reply(keys.swap.clone(), encode(keys.tag, &reply))
            .wait();
        counts.forwarded.swap += 1;
    }
    Ok(counts)
}

/// The supervisor's reply to request `id`, within [`ANSWER_WITHIN`].
fn answer(
    replies: &asv_ipc::Receiver<SwapReply>,
    id: u64,
    stop: &AtomicBool,
) -> Result<Option<SwapReply>, BridgeError> {
    let give_up = asv_ipc::monotonic_ns() + ANSWER_WITHIN.as_nanos() as u64;
    while crate::keep_going(stop, None) {
        let now = asv_ipc::monotonic_ns();
        if now >= give_up {
            break;
        }
        match replies.recv_until_ns(give_up.min(now + POLL.as_nanos() as u64)) {
            Ok(Some(r)) if r.id == id => return Ok(Some(r)),
            Ok(_) => {}
            Err(IpcError::TerminationRequested) => break,
            Err(e) => return Err(e.into()),
        }
    }
    Ok(None)
}

/// The shore's swap thread: serves this host's swap services (for `asv join` and `asv
/// swap` here) by asking the vessel.
pub fn shore(
    session: &zenoh::Session,
    prefix: &str,
    keys: &Keys,
    view: &LoopView,
    stop: &AtomicBool,
    ready: std::sync::mpsc::SyncSender<()>,
) -> Result<Counts, BridgeError> {
    let ipc = asv_ipc::Session::open(prefix, "bridge-shore-swap")?;
    let requests = ipc.receiver_with_buffer::<SwapRequest>(16)?;
    let replies = ipc.sender::<SwapReply>()?;
    let _ = ready.send(());
    let mut counts = Counts::default();
    while crate::keep_going(stop, None) {
        let deadline = asv_ipc::monotonic_ns() + POLL.as_nanos() as u64;
        let request = match requests.recv_until_ns(deadline) {
            Ok(Some(r)) => r,
            Ok(None) => continue,
            Err(IpcError::TerminationRequested) => break,
            Err(e) => return Err(e.into()),
        };
        counts.forwarded.swap += 1;
        let reply = ask(session, keys, &request, &mut counts);
        if request.mode == SwapRequest::JOIN && reply.status == 0 {
            view.grant(reply.epoch);
        }
        replies.send(reply)?;
    }
    Ok(counts)
}

/// How soon a query with no reply counts as one that reached no queryable (zenoh ends such
/// a query at once): asked again then, never after the vessel may have acted on it.
const UNROUTED: Duration = Duration::from_millis(500);

/// The vessel's reply to `request`, or a refusal saying why there is none. A query that
/// found no queryable (the vessel's swap thread not declared yet, or its declaration not
/// here yet) is asked again every 100 ms within [`QUERY_WITHIN`].
fn ask(
    session: &zenoh::Session,
    keys: &Keys,
    request: &SwapRequest,
    counts: &mut Counts,
) -> SwapReply {
    let give_up = Instant::now() + QUERY_WITHIN;
    loop {
        let asked = Instant::now();
        let left = give_up.saturating_duration_since(asked);
        if let Some(reply) = ask_once(session, keys, request, left, counts) {
            return reply;
        }
        if asked.elapsed() >= UNROUTED || Instant::now() + UNROUTED > give_up {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    refusal(
        request.id,
        &format!(
            "no answer from the vessel within {} s (is the link up?)",
            QUERY_WITHIN.as_secs()
        ),
    )
}

/// One query, answered within `within`; `None` without a good reply.
fn ask_once(
    session: &zenoh::Session,
    keys: &Keys,
    request: &SwapRequest,
    within: Duration,
    counts: &mut Counts,
) -> Option<SwapReply> {
    let got = session
        .get(keys.swap.clone())
        .payload(encode(keys.tag, request))
        .timeout(within)
        .wait();
    let replies = match got {
        Ok(r) => r,
        Err(e) => {
            tracing::warn!("cannot ask the vessel: {e}");
            return None;
        }
    };
    while let Ok(reply) = replies.recv() {
        let Ok(sample) = reply.result() else { continue };
        counts.received.swap += 1;
        match decode::<SwapReply>(keys.tag, &sample.payload().to_bytes()) {
            Ok(r) if r.id == request.id => return Some(r),
            Ok(_) => counts.refused.count(&Refusal::Forged),
            Err(why) => counts.refused.count(&why),
        }
    }
    None
}
