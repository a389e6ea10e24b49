//! Typed subscriber with its paired event listener, and the wait strategies of the tick path.
//!
//! ## How waiting works
//!
//! Samples travel through the subscriber; the listener only says "something happened".
//! Notifications coalesce, so samples are never counted by events: every wait first polls
//! the subscriber, then drains the listener (which re-arms it), polls the subscriber once
//! more (closing the race with a sample sent in between), and only then sleeps in `ppoll`
//! on the listener's socket. A wake-up therefore always consumes the pending events, and a
//! waiting process never spins on stale ones.
//!
//! Why no wake-up is lost and why a spinning receiver costs its sender nothing: iceoryx2
//! keeps each listener's notification state (idle, pending, notified) in shared memory, and
//! a notify makes its syscall only when that state is not *notified*. A sender publishes
//! before it notifies; a receiver resets the state (drain) before its second look at the
//! subscriber. So a sample published before the reset is seen by that look, and one
//! published after it finds the state *idle* or *pending* and sends the datagram that ends
//! the `ppoll`. While a receiver spins it never drains, the state stays *notified*, and the
//! sender's notify is a shared-memory read only.
//!
//! iceoryx2's own `Listener::timed_wait` is not used: it sleeps through `SO_RCVTIMEO`, which
//! the kernel rounds to scheduler ticks (measured here: 5-12 ms for a 50 µs timeout), and a
//! timeout below 1 µs even means "forever". `ppoll` sleeps on a high-resolution timer.
//!
//! ## Signals
//!
//! A blocking wait returns [`IpcError::TerminationRequested`] when SIGINT/SIGTERM arrives
//! while it blocks (or just before), within [`SIGNAL_LATENCY`](crate::SIGNAL_LATENCY) even
//! when the signal is delivered to another thread. A signal that was already seen through
//! [`termination_requested`](crate::termination_requested) does not abort later waits, so a
//! process that is shutting down on purpose can still wait for and drain its last samples.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use crate::error::{IpcError, Result};
use crate::signals;
use crate::spec::{Payload, ServiceSpec};
use crate::time::{duration_ns, instant_to_monotonic_ns, monotonic_ns, ns_to_timespec};

/// Options of a receiver; `Default` gives the service's default buffer and no history.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReceiverOptions {
    /// Samples buffered before the oldest is overwritten (`None`: the service default;
    /// capped at the service's maximum).
    pub buffer_size: Option<usize>,
    /// How many of the publisher's history samples to receive on connecting (capped at the
    /// service's history size). iceoryx2 defaults to *all*; we default to none.
    pub history: usize,
}

/// Receives `T` and waits for it efficiently.
pub struct Receiver<T: Payload> {
    subscriber: Subscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
    fd: i32,
    service: &'static str,
}

impl<T: Payload> std::fmt::Debug for Receiver<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Receiver")
            .field("service", &self.service)
            .field("buffer_size", &self.subscriber.buffer_size())
            .finish_non_exhaustive()
    }
}

impl<T: Payload> Receiver<T> {
    pub(crate) fn new(
        spec: &ServiceSpec,
        options: ReceiverOptions,
        pubsub: &PubSubFactory<ipc::Service, T, ()>,
        event: &EventFactory<ipc::Service>,
    ) -> Result<Self> {
        let service = spec.name;
        let subscriber = create_subscriber(spec, options, pubsub)?;
        let listener = event
            .listener_builder()
            .create()
            .map_err(|e| IpcError::PortCreation {
                service,
                port: "listener",
                reason: format!("{e:?}"),
            })?;
        // SAFETY: the descriptor is only polled, never closed or read, and `listener`
        // (its owner) lives exactly as long as `self`.
        let fd = unsafe { listener.file_descriptor().native_handle() };
        Ok(Self {
            subscriber,
            listener,
            fd,
            service,
        })
    }

    /// The service name, for logs.
    pub fn service(&self) -> &'static str {
        self.service
    }

    /// The buffer size this receiver got.
    pub fn buffer_size(&self) -> usize {
        self.subscriber.buffer_size()
    }

    /// The oldest buffered sample, if any; never blocks.
    pub fn try_recv(&self) -> Result<Option<T>> {
        receive_one(&self.subscriber, self.service)
    }

    /// Hands every buffered sample, oldest first, to `f`; returns how many. Never blocks.
    pub fn drain(&self, f: &mut impl FnMut(T)) -> Result<usize> {
        drain_all(&self.subscriber, self.service, f)
    }

    /// Whether a sample is buffered, without taking it.
    pub fn has_data(&self) -> Result<bool> {
        self.subscriber
            .has_samples()
            .map_err(|e| IpcError::Receive {
                service: self.service,
                reason: format!("{e:?}"),
            })
    }

    /// Blocks up to `timeout` for the next sample; `Ok(None)` on timeout.
    pub fn recv_blocking(&self, timeout: Duration) -> Result<Option<T>> {
        let now = monotonic_ns();
        self.wait(now, now.saturating_add(duration_ns(timeout)))
    }

    /// Busy-polls for up to `spin` (lowest latency, burns the core), then blocks; gives up
    /// after `timeout` in total. `Ok(None)` on timeout.
    pub fn recv_spin_then_block(&self, spin: Duration, timeout: Duration) -> Result<Option<T>> {
        let now = monotonic_ns();
        self.wait(
            now.saturating_add(duration_ns(spin)),
            now.saturating_add(duration_ns(timeout)),
        )
    }

    /// Blocks until `deadline` for the next sample; `Ok(None)` once it has passed.
    pub fn recv_until(&self, deadline: Instant) -> Result<Option<T>> {
        self.wait(0, instant_to_monotonic_ns(deadline))
    }

    /// Blocks until the absolute CLOCK_MONOTONIC time `deadline_ns` (e.g. a tick deadline
    /// `t0 + k * period + budget`); `Ok(None)` once it has passed.
    pub fn recv_until_ns(&self, deadline_ns: u64) -> Result<Option<T>> {
        self.wait(0, deadline_ns)
    }

    /// Like [`Receiver::recv_until_ns`], but busy-polls until `spin_until_ns` first.
    pub fn recv_spin_until_ns(&self, spin_until_ns: u64, deadline_ns: u64) -> Result<Option<T>> {
        self.wait(spin_until_ns, deadline_ns)
    }

    /// Waits until `deadline_ns` for a sample for which `keep` is true, dropping the others
    /// (e.g. stale ticks, commands of an inactive epoch); `Ok(None)` once it has passed.
    pub fn recv_matching_until_ns(
        &self,
        deadline_ns: u64,
        mut keep: impl FnMut(&T) -> bool,
    ) -> Result<Option<T>> {
        loop {
            match self.wait(0, deadline_ns)? {
                Some(v) if keep(&v) => return Ok(Some(v)),
                Some(_) => continue,
                None => return Ok(None),
            }
        }
    }

    fn wait(&self, spin_until_ns: u64, deadline_ns: u64) -> Result<Option<T>> {
        // Spin phase: poll only the subscriber. The listener stays "notified", which also
        // spares the sender its wake-up syscall.
        loop {
            if let Some(v) = self.try_recv()? {
                return Ok(Some(v));
            }
            let now = monotonic_ns();
            if now >= spin_until_ns || now >= deadline_ns {
                break;
            }
            // Yield rather than pause: on a 2-core machine the loop's other processes (the
            // recorder, the reference) are runnable beside two spinners, and a spinner that
            // yields lends them its core instead of being preempted while it works (lockstep
            // 10,000 ticks: 25–33k → 41–49k ticks/s; p90 state→cmd 122 → 17 µs). With nobody
            // else runnable the yield returns at once.
            std::thread::yield_now();
        }
        loop {
            if let Some(v) = self.try_recv()? {
                return Ok(Some(v));
            }
            self.drain_events()?;
            if let Some(v) = self.try_recv()? {
                return Ok(Some(v));
            }
            let now = monotonic_ns();
            if now >= deadline_ns {
                return Ok(None);
            }
            poll_fds(&mut [self.pollfd()], deadline_ns - now, self.service)?;
        }
    }

    /// Consumes pending wake-ups and re-arms the listener.
    fn drain_events(&self) -> Result<()> {
        match self.listener.try_wait(|_| {}) {
            Ok(_) => Ok(()),
            Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => {
                if signals::new_termination_signal() {
                    Err(IpcError::TerminationRequested)
                } else {
                    Ok(())
                }
            }
            Err(e) => Err(IpcError::Wait {
                service: self.service,
                reason: format!("{e:?}"),
            }),
        }
    }

    fn pollfd(&self) -> libc::pollfd {
        libc::pollfd {
            fd: self.fd,
            events: libc::POLLIN,
            revents: 0,
        }
    }
}

/// The oldest buffered sample of `subscriber`, if any (shared by [`Receiver`] and [`Poller`]).
fn receive_one<T: Payload>(
    subscriber: &Subscriber<ipc::Service, T, ()>,
    service: &'static str,
) -> Result<Option<T>> {
    match subscriber.receive() {
        Ok(Some(sample)) => Ok(Some(*sample.payload())),
        Ok(None) => Ok(None),
        Err(e) => Err(IpcError::Receive {
            service,
            reason: format!("{e:?}"),
        }),
    }
}

/// Hands every buffered sample of `subscriber`, oldest first, to `f`; returns how many.
fn drain_all<T: Payload>(
    subscriber: &Subscriber<ipc::Service, T, ()>,
    service: &'static str,
    f: &mut impl FnMut(T),
) -> Result<usize> {
    let mut n = 0;
    while let Some(v) = receive_one(subscriber, service)? {
        f(v);
        n += 1;
    }
    Ok(n)
}

/// Creates the subscriber of a [`Receiver`] or [`Poller`].
fn create_subscriber<T: Payload>(
    spec: &ServiceSpec,
    options: ReceiverOptions,
    pubsub: &PubSubFactory<ipc::Service, T, ()>,
) -> Result<Subscriber<ipc::Service, T, ()>> {
    let buffer = options
        .buffer_size
        .unwrap_or(spec.default_buffer_size)
        .clamp(1, spec.subscriber_max_buffer_size);
    pubsub
        .subscriber_builder()
        .buffer_size(buffer)
        .history_request(options.history.min(spec.history_size))
        .create()
        .map_err(|e| IpcError::PortCreation {
            service: spec.name,
            port: "subscriber",
            reason: format!("{e:?}"),
        })
}

/// Receives `T` without wake-ups, for consumers that poll on their own timer (the
/// supervisor's recorder, the reference generator watching the plant's progress). It has no
/// listener, so a publisher's `notify()` neither wakes it nor costs a syscall for it: the
/// tick path pays only for the peers that really wait.
pub struct Poller<T: Payload> {
    subscriber: Subscriber<ipc::Service, T, ()>,
    service: &'static str,
}

impl<T: Payload> std::fmt::Debug for Poller<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Poller")
            .field("service", &self.service)
            .field("buffer_size", &self.subscriber.buffer_size())
            .finish()
    }
}

impl<T: Payload> Poller<T> {
    pub(crate) fn new(
        spec: &ServiceSpec,
        options: ReceiverOptions,
        pubsub: &PubSubFactory<ipc::Service, T, ()>,
    ) -> Result<Self> {
        Ok(Self {
            subscriber: create_subscriber(spec, options, pubsub)?,
            service: spec.name,
        })
    }

    /// The buffer size this poller got.
    pub fn buffer_size(&self) -> usize {
        self.subscriber.buffer_size()
    }

    /// The oldest buffered sample, if any; never blocks.
    pub fn try_recv(&self) -> Result<Option<T>> {
        receive_one(&self.subscriber, self.service)
    }

    /// Hands every buffered sample, oldest first, to `f`; returns how many. Never blocks.
    pub fn drain(&self, f: &mut impl FnMut(T)) -> Result<usize> {
        drain_all(&self.subscriber, self.service, f)
    }
}

/// Something [`wait_any`] can wait on: every [`Receiver`].
pub trait Waitable {
    /// Drains pending wake-ups; true if data is ready now.
    fn prepare(&self) -> Result<bool>;
    /// The descriptor that becomes readable on a wake-up.
    fn raw_fd(&self) -> i32;
    /// Service name, for errors.
    fn service_name(&self) -> &'static str;
}

impl<T: Payload> Waitable for Receiver<T> {
    fn prepare(&self) -> Result<bool> {
        if self.has_data()? {
            return Ok(true);
        }
        self.drain_events()?;
        self.has_data()
    }

    fn raw_fd(&self) -> i32 {
        self.fd
    }

    fn service_name(&self) -> &'static str {
        self.service
    }
}

/// Upper bound on receivers per [`wait_any`] call (no allocation in the wait path).
pub const MAX_WAIT_ANY: usize = 8;

/// Blocks until any of `receivers` has data or CLOCK_MONOTONIC `deadline_ns` passes; returns
/// whether one has data (then `try_recv`/`drain` them). Lets a process wait on, say,
/// commands and control messages at once.
pub fn wait_any(receivers: &[&dyn Waitable], deadline_ns: u64) -> Result<bool> {
    let n = receivers.len();
    if n == 0 || n > MAX_WAIT_ANY {
        return Err(IpcError::Wait {
            service: "wait_any",
            reason: format!("needs 1..={MAX_WAIT_ANY} receivers, got {n}"),
        });
    }
    loop {
        for r in receivers {
            if r.prepare()? {
                return Ok(true);
            }
        }
        let now = monotonic_ns();
        if now >= deadline_ns {
            return Ok(false);
        }
        let mut fds = [libc::pollfd {
            fd: -1,
            events: libc::POLLIN,
            revents: 0,
        }; MAX_WAIT_ANY];
        for (slot, r) in fds.iter_mut().zip(receivers) {
            slot.fd = r.raw_fd();
        }
        poll_fds(
            &mut fds[..n],
            deadline_ns - now,
            receivers[0].service_name(),
        )?;
    }
}

/// `ppoll` for up to `timeout_ns`. Returns `TerminationRequested` if SIGINT/SIGTERM arrived
/// since iceoryx2's signal state was last read (just before, or during the sleep); other
/// signals (EINTR) are a normal, early return.
fn poll_fds(fds: &mut [libc::pollfd], timeout_ns: u64, service: &'static str) -> Result<()> {
    // A termination signal that landed just before this call would not interrupt ppoll.
    if signals::new_termination_signal() {
        return Err(IpcError::TerminationRequested);
    }
    // Sleep in slices: in a multi-threaded process the signal may be delivered to another
    // thread and never interrupt this ppoll.
    let ts = ns_to_timespec(timeout_ns.min(crate::signals::POLL_SLICE_NS));
    // SAFETY: `fds` is a valid, writable slice of pollfd; `ts` outlives the call; a null
    // signal mask keeps the current one.
    let rc = unsafe {
        libc::ppoll(
            fds.as_mut_ptr(),
            fds.len() as libc::nfds_t,
            &ts,
            std::ptr::null(),
        )
    };
    if rc >= 0 {
        return Ok(());
    }
    let err = std::io::Error::last_os_error();
    if err.raw_os_error() == Some(libc::EINTR) {
        if signals::new_termination_signal() {
            return Err(IpcError::TerminationRequested);
        }
        return Ok(());
    }
    Err(IpcError::Wait {
        service,
        reason: format!("ppoll: {err}"),
    })
}
