//! What the plant reads and writes, as a trait: [`IpcPlantPorts`] are the run's iceoryx2
//! services; the unit tests drive the same loop through a fake.

use std::time::Duration;

use anyhow::Result;
use asv_ipc::samples::{
    AppliedSample, CommandSample, ControlSample, ReadySample, RecorderProgress, StateSample,
};
use asv_ipc::{Receiver, Sender, Session};

use crate::handshake::Handshake;

/// How long the plant waits for the supervisor's START.
pub const START_TIMEOUT: Duration = Duration::from_secs(30);

/// The plant's view of the run.
pub trait PlantPorts {
    /// Says "ready" until START; tick 0's CLOCK_MONOTONIC time, ns.
    fn wait_for_start(&mut self) -> Result<u64>;
    /// Publishes a state; `wake`: notify the waiting peers (a skipped tick's state is for the
    /// record only and wakes nobody).
    fn publish_state(&mut self, state: StateSample, wake: bool) -> Result<()>;
    /// Publishes what was applied over a tick (read by polling: no wake-up).
    fn publish_applied(&mut self, applied: AppliedSample) -> Result<()>;
    /// Makes the newest applied sample reach subscribers that joined since (a restarted
    /// controller resumes from it).
    fn refresh_applied(&mut self) -> Result<()>;
    /// The next command: polls until `spin_until_ns`, then blocks until `until_ns`.
    fn recv_command(&mut self, spin_until_ns: u64, until_ns: u64) -> Result<Option<CommandSample>>;
    /// Says "alive" while waiting for a command in lockstep.
    fn heartbeat(&mut self) -> Result<()>;
    /// Lockstep: the newest drain mark the recorder has sent (`applied_done`), if any came.
    fn recorder_progress(&mut self) -> Result<Option<u64>>;
    /// Lockstep: waits until `until_ns` for the recorder's next drain mark.
    fn wait_recorder(&mut self, until_ns: u64) -> Result<Option<u64>>;
    /// Hands run-control samples other than STOP to `other`; whether STOP came.
    fn control(&mut self, other: &mut dyn FnMut(&ControlSample)) -> Result<bool>;
    /// Whether SIGINT or SIGTERM arrived.
    fn terminated(&self) -> bool;
}

/// The iceoryx2 services of a run, as the plant opens them.
pub struct IpcPlantPorts {
    states: Sender<StateSample>,
    applied: Sender<AppliedSample>,
    commands: Receiver<CommandSample>,
    recorder: Receiver<RecorderProgress>,
    handshake: Handshake,
    // Last: the session outlives its ports.
    _session: Session,
}

impl IpcPlantPorts {
    /// Joins the run under `prefix` as node `plant`.
    pub fn open(prefix: &str) -> Result<Self> {
        let session = Session::open(prefix, "plant")?;
        Ok(Self {
            states: session.sender::<StateSample>()?,
            applied: session.sender::<AppliedSample>()?,
            commands: session.receiver::<CommandSample>()?,
            recorder: session.receiver::<RecorderProgress>()?,
            handshake: Handshake::open(&session, ReadySample::PLANT, 0, Default::default())?,
            _session: session,
        })
    }
}

impl PlantPorts for IpcPlantPorts {
    fn wait_for_start(&mut self) -> Result<u64> {
        self.handshake.wait_for_start(START_TIMEOUT)
    }
    fn publish_state(&mut self, state: StateSample, wake: bool) -> Result<()> {
        if wake {
            self.states.send(state)?;
        } else {
            self.states.send_without_notify(state)?;
        }
        Ok(())
    }
    fn publish_applied(&mut self, applied: AppliedSample) -> Result<()> {
        Ok(self.applied.send_without_notify(applied)?)
    }
    fn refresh_applied(&mut self) -> Result<()> {
        Ok(self.applied.update_connections()?)
    }
    fn recv_command(&mut self, spin_until_ns: u64, until_ns: u64) -> Result<Option<CommandSample>> {
        Ok(self.commands.recv_spin_until_ns(spin_until_ns, until_ns)?)
    }
    fn heartbeat(&mut self) -> Result<()> {
        self.handshake.heartbeat()
    }
    fn recorder_progress(&mut self) -> Result<Option<u64>> {
        let mut newest = None;
        self.recorder
            .drain(&mut |p| newest = newest.max(Some(p.applied_done)))?;
        Ok(newest)
    }
    fn wait_recorder(&mut self, until_ns: u64) -> Result<Option<u64>> {
        let first = self.recorder.recv_until_ns(until_ns)?;
        let newest = self.recorder_progress()?;
        Ok(first.map(|p| p.applied_done).max(newest))
    }
    fn control(&mut self, other: &mut dyn FnMut(&ControlSample)) -> Result<bool> {
        self.handshake.stop_requested(other)
    }
    fn terminated(&self) -> bool {
        asv_ipc::termination_requested()
    }
}
