//! Typed publisher with its paired event notifier.

use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use crate::error::{IpcError, Result};
use crate::spec::Payload;

/// Publishes `T` and wakes the service's receivers.
///
/// A send never blocks (safe overflow: a full receiver loses its oldest sample) and never
/// allocates. Wake-ups coalesce: a receiver that has not drained its listener since the
/// last notification costs the sender no syscall at all.
pub struct Sender<T: Payload> {
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
    service: &'static str,
}

impl<T: Payload> std::fmt::Debug for Sender<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sender")
            .field("service", &self.service)
            .finish_non_exhaustive()
    }
}

impl<T: Payload> Sender<T> {
    pub(crate) fn new(
        service: &'static str,
        pubsub: &PubSubFactory<ipc::Service, T, ()>,
        event: &EventFactory<ipc::Service>,
    ) -> Result<Self> {
        let publisher = pubsub
            .publisher_builder()
            .max_loaned_samples(2)
            .create()
            .map_err(|e| IpcError::PortCreation {
                service,
                port: "publisher",
                reason: format!("{e:?}"),
            })?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| IpcError::PortCreation {
                service,
                port: "notifier",
                reason: format!("{e:?}"),
            })?;
        Ok(Self {
            publisher,
            notifier,
            service,
        })
    }

    /// The service name, for logs.
    pub fn service(&self) -> &'static str {
        self.service
    }

    /// Publishes `value` (loan, write in place, send) and notifies the receivers.
    pub fn send(&self, value: T) -> Result<()> {
        self.send_without_notify(value)?;
        self.notify()
    }

    /// Publishes without waking anyone; follow a batch with one [`Sender::notify`].
    pub fn send_without_notify(&self, value: T) -> Result<()> {
        let sample = self.publisher.loan_uninit().map_err(|e| IpcError::Send {
            service: self.service,
            reason: format!("loan: {e:?}"),
        })?;
        sample
            .write_payload(value)
            .send()
            .map_err(|e| IpcError::Send {
                service: self.service,
                reason: format!("{e:?}"),
            })?;
        Ok(())
    }

    /// Connects receivers that joined since the last send and hands them the history they
    /// asked for. iceoryx2 does this only on a send, so a publisher that has nothing new to
    /// say (a reference generator that is done) calls this to serve late joiners.
    pub fn update_connections(&self) -> Result<()> {
        self.publisher
            .update_connections()
            .map_err(|e| IpcError::Send {
                service: self.service,
                reason: format!("update connections: {e:?}"),
            })
    }

    /// Wakes every receiver of the service.
    pub fn notify(&self) -> Result<()> {
        self.notifier.notify().map_err(|e| IpcError::Send {
            service: self.service,
            reason: format!("notify: {e:?}"),
        })?;
        Ok(())
    }
}
