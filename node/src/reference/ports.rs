//! What the reference generator reads and writes, as a trait: [`IpcReferencePorts`] are the
//! run's iceoryx2 services; the unit tests drive the same loop through a fake.

use std::time::Duration;

use anyhow::Result;
use asv_ipc::samples::{ReadySample, ReferenceSample, StateSample};
use asv_ipc::{Poller, Sender, Session};

use crate::handshake::Handshake;

/// How long the generator waits for the supervisor's START.
pub const START_TIMEOUT: Duration = Duration::from_secs(30);

/// The reference generator's view of the run.
pub trait ReferencePorts {
    /// Says "ready" until START; tick 0's CLOCK_MONOTONIC time, ns.
    fn wait_for_start(&mut self) -> Result<u64>;
    /// Publishes `ref_k` without waking anyone (a batch is announced by [`Self::notify`]).
    fn publish(&mut self, reference: ReferenceSample) -> Result<()>;
    /// Wakes the controllers for the batch just published.
    fn notify(&mut self) -> Result<()>;
    /// Serves the history to subscribers that joined since the last batch (a controller
    /// started late).
    fn refresh(&mut self) -> Result<()>;
    /// Hands every state the plant published since the last look to `f` (its progress).
    fn drain_progress(&mut self, f: &mut dyn FnMut(StateSample)) -> Result<()>;
    /// Whether the supervisor asked it to stop (non-blocking).
    fn stop_requested(&mut self) -> Result<bool>;
    /// Whether SIGINT or SIGTERM arrived.
    fn terminated(&self) -> bool;
}

/// The iceoryx2 services of a run, as the reference generator opens them.
pub struct IpcReferencePorts {
    out: Sender<ReferenceSample>,
    progress: Poller<StateSample>,
    handshake: Handshake,
    // Last: the session outlives its ports.
    _session: Session,
}

impl IpcReferencePorts {
    /// Joins the run under `prefix` as node `reference`.
    pub fn open(prefix: &str) -> Result<Self> {
        let session = Session::open(prefix, "reference")?;
        Ok(Self {
            out: session.sender::<ReferenceSample>()?,
            progress: session.poller::<StateSample>(asv_ipc::RECORDER_BUFFER)?,
            handshake: Handshake::open(&session, ReadySample::REFERENCE, 0, Default::default())?,
            _session: session,
        })
    }
}

impl ReferencePorts for IpcReferencePorts {
    fn wait_for_start(&mut self) -> Result<u64> {
        self.handshake.wait_for_start(START_TIMEOUT)
    }
    fn publish(&mut self, reference: ReferenceSample) -> Result<()> {
        Ok(self.out.send_without_notify(reference)?)
    }
    fn notify(&mut self) -> Result<()> {
        Ok(self.out.notify()?)
    }
    fn refresh(&mut self) -> Result<()> {
        Ok(self.out.update_connections()?)
    }
    fn drain_progress(&mut self, f: &mut dyn FnMut(StateSample)) -> Result<()> {
        self.progress.drain(&mut |s| f(s))?;
        Ok(())
    }
    fn stop_requested(&mut self) -> Result<bool> {
        self.handshake.stop_requested(|_| {})
    }
    fn terminated(&self) -> bool {
        asv_ipc::termination_requested()
    }
}
