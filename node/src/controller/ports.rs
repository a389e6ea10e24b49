//! What a controller instance reads and writes, as a trait: [`IpcPorts`] are the iceoryx2
//! services of a run; the unit tests drive the same loop through an in-memory fake.

use std::time::Duration;

use anyhow::Result;
use asv_ipc::samples::{
    AppliedSample, CommandSample, ControllerName, ReadySample, ReferenceSample, StateSample,
};
use asv_ipc::{Poller, Receiver, ReceiverOptions, Sender, Session};

use crate::handshake::Handshake;

/// How long a controller waits for the supervisor's START.
pub const START_TIMEOUT: Duration = Duration::from_secs(30);

/// A controller instance's view of the run.
pub trait ControllerPorts {
    /// Says "ready" until the supervisor says START; tick 0's CLOCK_MONOTONIC time, ns.
    fn wait_for_start(&mut self) -> Result<u64>;
    /// Hands every pending state to `f`, oldest first.
    fn drain_states(&mut self, f: &mut dyn FnMut(StateSample)) -> Result<()>;
    /// The next state: polls until `spin_until_ns`, then blocks until `until_ns` (`None`:
    /// none came).
    fn recv_state(&mut self, spin_until_ns: u64, until_ns: u64) -> Result<Option<StateSample>>;
    /// Hands every pending reference to `f`.
    fn drain_references(&mut self, f: &mut dyn FnMut(ReferenceSample)) -> Result<()>;
    /// The next reference, as [`ControllerPorts::recv_state`].
    fn recv_reference(
        &mut self,
        spin_until_ns: u64,
        until_ns: u64,
    ) -> Result<Option<ReferenceSample>>;
    /// While watching (a standby or a new instance): other instances' commands and the
    /// plant's applied samples.
    fn drain_watch(
        &mut self,
        commands: &mut dyn FnMut(CommandSample),
        applied: &mut dyn FnMut(AppliedSample),
    ) -> Result<()>;
    /// Whether the watch ports are still open.
    fn watching(&self) -> bool;
    /// Closes the watch ports once the instance commands the loop (so that its own commands'
    /// notifications do not pile up in a listener nobody drains).
    fn stop_watching(&mut self);
    /// Publishes a command.
    fn send_command(&mut self, command: CommandSample) -> Result<()>;
    /// Tells the supervisor this instance is alive while it has nothing else to say.
    fn heartbeat(&mut self) -> Result<()>;
    /// Whether the supervisor asked this instance to stop (non-blocking).
    fn stop_requested(&mut self) -> Result<bool>;
    /// Whether SIGINT or SIGTERM arrived.
    fn terminated(&self) -> bool;
}

/// The iceoryx2 services of a run, as a controller instance of `epoch` opens them.
pub struct IpcPorts {
    states: Receiver<StateSample>,
    references: Receiver<ReferenceSample>,
    watch: Option<(Receiver<CommandSample>, Poller<AppliedSample>)>,
    commands: Sender<CommandSample>,
    handshake: Handshake,
    // Last: the session outlives its ports.
    _session: Session,
}

impl IpcPorts {
    /// Opens the ports of instance `epoch` under `prefix`.
    pub fn open(prefix: &str, epoch: u32, name: ControllerName) -> Result<Self> {
        let session = Session::open(prefix, &format!("controller-{epoch}"))?;
        let states = session.receiver_on::<StateSample>(
            &asv_ipc::spec::STATE,
            ReceiverOptions {
                buffer_size: None,
                // A restarted instance must see the state the plant is waiting on.
                history: 1,
            },
        )?;
        // With history: an instance started mid-run needs the references already published.
        let references = session.receiver_on::<ReferenceSample>(
            &asv_ipc::spec::REFERENCE,
            ReceiverOptions {
                buffer_size: Some(2 * asv_ipc::spec::REFERENCE_HISTORY),
                history: asv_ipc::spec::REFERENCE_HISTORY,
            },
        )?;
        let watch = Some((
            session.receiver::<CommandSample>()?,
            // History 1: the command the plant holds right now, even when it was applied
            // before this instance connected (lockstep: the plant waits at the tick the old
            // one died in).
            session.poller_with_history::<AppliedSample>(64, 1)?,
        ));
        let commands = session.sender::<CommandSample>()?;
        let handshake = Handshake::open(&session, ReadySample::CONTROLLER, epoch, name)?;
        Ok(Self {
            states,
            references,
            watch,
            commands,
            handshake,
            _session: session,
        })
    }
}

impl ControllerPorts for IpcPorts {
    fn wait_for_start(&mut self) -> Result<u64> {
        self.handshake.wait_for_start(START_TIMEOUT)
    }
    fn drain_states(&mut self, f: &mut dyn FnMut(StateSample)) -> Result<()> {
        self.states.drain(&mut |s| f(s))?;
        Ok(())
    }
    fn recv_state(&mut self, spin_until_ns: u64, until_ns: u64) -> Result<Option<StateSample>> {
        Ok(self.states.recv_spin_until_ns(spin_until_ns, until_ns)?)
    }
    fn drain_references(&mut self, f: &mut dyn FnMut(ReferenceSample)) -> Result<()> {
        self.references.drain(&mut |r| f(r))?;
        Ok(())
    }
    fn recv_reference(
        &mut self,
        spin_until_ns: u64,
        until_ns: u64,
    ) -> Result<Option<ReferenceSample>> {
        Ok(self
            .references
            .recv_spin_until_ns(spin_until_ns, until_ns)?)
    }
    fn drain_watch(
        &mut self,
        commands: &mut dyn FnMut(CommandSample),
        applied: &mut dyn FnMut(AppliedSample),
    ) -> Result<()> {
        if let Some((c, a)) = &self.watch {
            c.drain(&mut |x| commands(x))?;
            a.drain(&mut |x| applied(x))?;
        }
        Ok(())
    }
    fn watching(&self) -> bool {
        self.watch.is_some()
    }
    fn stop_watching(&mut self) {
        self.watch = None;
    }
    fn send_command(&mut self, command: CommandSample) -> Result<()> {
        Ok(self.commands.send(command)?)
    }
    fn heartbeat(&mut self) -> Result<()> {
        self.handshake.heartbeat()
    }
    fn stop_requested(&mut self) -> Result<bool> {
        self.handshake.stop_requested(|_| {})
    }
    fn terminated(&self) -> bool {
        asv_ipc::termination_requested()
    }
}
