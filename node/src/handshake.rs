//! Ready, start, heartbeat and stop: the run-control conversation every loop process has with
//! the supervisor.

use std::time::Duration;

use anyhow::{anyhow, bail, Result};
use asv_ipc::samples::{ControlSample, ControllerName, ReadySample};
use asv_ipc::{Receiver, ReceiverOptions, Sender, Session};

/// The ports every loop process has for the handshake.
pub struct Handshake {
    /// Ready and heartbeat to the supervisor.
    pub ready: Sender<ReadySample>,
    /// Run control from the supervisor (START, STOP, ACTIVATE_EPOCH).
    pub control: Receiver<ControlSample>,
    me: ReadySample,
}

impl Handshake {
    /// Opens the ports; `process`, `epoch` and (for a controller) its law's `name` say who
    /// we are. Open it last: its ready samples report now as when all ports were open.
    pub fn open(session: &Session, process: u32, epoch: u32, name: ControllerName) -> Result<Self> {
        let ready = session.sender::<ReadySample>()?;
        let control = session.receiver_on::<ControlSample>(
            &asv_ipc::spec::CONTROL,
            ReceiverOptions {
                buffer_size: None,
                history: asv_ipc::spec::CONTROL.history_size,
            },
        )?;
        let (t_join_ns, t_node_ns) = session.joined_ns();
        Ok(Self {
            ready,
            control,
            me: ReadySample {
                process,
                epoch,
                pid: std::process::id(),
                name,
                _pad: 0,
                t_join_ns,
                t_node_ns,
                t_ports_ns: asv_ipc::monotonic_ns(),
            },
        })
    }

    /// Says "ready" (every 20 ms) until the supervisor says START; returns tick 0's absolute
    /// CLOCK_MONOTONIC time in ns.
    pub fn wait_for_start(&self, timeout: Duration) -> Result<u64> {
        let give_up = asv_ipc::monotonic_ns() + timeout.as_nanos() as u64;
        loop {
            self.ready.send(self.me)?;
            let slice_end = asv_ipc::monotonic_ns() + 20_000_000;
            while let Some(c) = self.control.recv_until_ns(slice_end)? {
                match c.kind {
                    ControlSample::START => return Ok(c.arg),
                    ControlSample::STOP => bail!("stopped by the supervisor before the start"),
                    _ => {}
                }
            }
            if asv_ipc::termination_requested() {
                bail!("terminated before the start");
            }
            if asv_ipc::monotonic_ns() > give_up {
                return Err(anyhow!("no START from the supervisor within {timeout:?}"));
            }
        }
    }

    /// Tells the supervisor this process is alive while it has nothing else to say (a
    /// controller waiting for a plant that does not tick is not hung).
    pub fn heartbeat(&self) -> Result<()> {
        self.ready.send(self.me)?;
        Ok(())
    }

    /// Whether the supervisor has asked this process to stop (non-blocking); other control
    /// samples are handed to `other`.
    pub fn stop_requested(&self, mut other: impl FnMut(&ControlSample)) -> Result<bool> {
        let mut stop = false;
        while let Some(c) = self.control.try_recv()? {
            if c.kind == ControlSample::STOP {
                stop = true;
            } else {
                other(&c);
            }
        }
        Ok(stop)
    }
}
