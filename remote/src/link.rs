//! What both sides do with zenoh: publishers tuned for latency and no loss, and
//! subscribers that hand their samples to a bounded queue without ever blocking zenoh.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::Instant;

use zenoh::bytes::ZBytes;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::{Session, Wait};

use crate::BridgeError;

/// The sample keys of a run (see [`crate::keys`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    State,
    Reference,
    Control,
    Command,
    Ready,
    /// The vessel's own controllers' commands, for the shore's standbys.
    OnboardCommand,
    Applied,
}

/// One message from zenoh, stamped on arrival (the flood check needs arrival times, not
/// the times the forwarding thread got to them).
#[derive(Debug)]
pub struct Inbound {
    pub topic: Topic,
    pub at: Instant,
    pub payload: ZBytes,
}

/// A bounded queue from zenoh's callbacks to one forwarding thread. When it is full the
/// message is dropped and counted: zenoh's own FIFO handler would block zenoh's receive task
/// instead, stalling every key of the link behind one flooded one.
///
/// Messages longer than `max_len` (no sample is) are dropped on arrival and counted as
/// refused for their size, so a full queue holds `capacity` small messages at most.
#[derive(Debug)]
pub struct Inbox {
    tx: SyncSender<Inbound>,
    max_len: usize,
    /// Messages dropped because the queue was full.
    dropped: Arc<AtomicU64>,
    /// Messages dropped because they were longer than any sample.
    oversized: Arc<AtomicU64>,
}

impl Inbox {
    /// A queue of `capacity` messages of at most `max_len` bytes, and its receiving end for
    /// the forwarding thread.
    pub fn new(capacity: usize, max_len: usize) -> (Self, Receiver<Inbound>) {
        let (tx, rx) = std::sync::mpsc::sync_channel(capacity);
        let inbox = Self {
            tx,
            max_len,
            dropped: Arc::new(AtomicU64::new(0)),
            oversized: Arc::new(AtomicU64::new(0)),
        };
        (inbox, rx)
    }

    /// Ends a mode: the counts of its threads (named `up`, `down`, `swap`) merged into
    /// `counts`, the session closed, and what the inbox dropped added (both modes end this
    /// way).
    pub fn finish(
        &self,
        session: Session,
        mut counts: crate::counts::Counts,
        threads: [std::thread::Result<Result<crate::counts::Counts, BridgeError>>; 3],
    ) -> Result<crate::counts::Counts, BridgeError> {
        let mut result = Ok(());
        for (name, t) in ["up", "down", "swap"].into_iter().zip(threads) {
            match t {
                Ok(Ok(c)) => counts.merge(&c),
                Ok(Err(e)) => result = result.and(Err(e)),
                Err(_) => result = result.and(Err(BridgeError::Panic(name))),
            }
        }
        let _ = session.close().wait();
        result.map(|()| {
            counts.refused.queue_full += self.dropped();
            counts.refused.size += self.oversized();
            counts
        })
    }

    /// How many messages were dropped because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// How many messages were dropped for being longer than any sample.
    pub fn oversized(&self) -> u64 {
        self.oversized.load(Ordering::Relaxed)
    }

    /// Subscribes to `key`, queueing its samples as `topic`.
    pub fn subscribe(
        &self,
        session: &Session,
        key: &str,
        topic: Topic,
    ) -> Result<Subscriber<()>, BridgeError> {
        let tx = self.tx.clone();
        let dropped = Arc::clone(&self.dropped);
        let oversized = Arc::clone(&self.oversized);
        let max_len = self.max_len;
        session
            .declare_subscriber(key.to_owned())
            .callback(move |sample| {
                if sample.payload().len() > max_len {
                    oversized.fetch_add(1, Ordering::Relaxed);
                    return;
                }
                let msg = Inbound {
                    topic,
                    at: Instant::now(),
                    payload: sample.payload().clone(),
                };
                if let Err(TrySendError::Full(_)) = tx.try_send(msg) {
                    dropped.fetch_add(1, Ordering::Relaxed);
                }
            })
            .wait()
            .map_err(|e| BridgeError::zenoh(format!("subscribing to {key}"), e))
    }
}

/// A publisher on `key`: express (sent at once, not held for batching), blocking instead of
/// dropping under congestion (the loop must not lose a tick), real-time priority.
pub fn publisher(session: &Session, key: &str) -> Result<Publisher<'static>, BridgeError> {
    session
        .declare_publisher(key.to_owned())
        .express(true)
        .congestion_control(CongestionControl::Block)
        .priority(Priority::RealTime)
        .wait()
        .map_err(|e| BridgeError::zenoh(format!("declaring a publisher on {key}"), e))
}

/// Puts one encoded sample.
pub fn put(publisher: &Publisher<'_>, bytes: Vec<u8>) -> Result<(), BridgeError> {
    publisher
        .put(bytes)
        .wait()
        .map_err(|e| BridgeError::zenoh(format!("putting on {}", publisher.key_expr()), e))
}
