//! A process's membership in one run: an iceoryx2 node under the run's prefix, configured
//! entirely in code.

use std::time::Duration;

use iceoryx2::config::Config;
use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::prelude::*;
use iceoryx2::service::attribute::AttributeVerifier;
use iceoryx2::service::builder::event::{EventCreateError, EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeCreateError, PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};

use crate::error::{IpcError, Result};
use crate::permissions::{
    iceoryx2_root, precreate_global_mgmt, prepare_root, tighten_after_node_creation,
};
use crate::prefix::normalize_prefix;
use crate::receiver::{Poller, Receiver, ReceiverOptions};
use crate::sender::Sender;
use crate::spec::{Payload, ServiceSpec, Topic};
use crate::{log_bridge, signals, PAYLOAD_VERSION};

/// Attribute key every service carries; peers with another payload version fail to open.
pub const VERSION_KEY: &str = "asv.payload_version";

/// How long `cleanup_dead_nodes` waits for another process that is cleaning the same node.
const CLEANUP_WAIT: Duration = Duration::from_millis(200);

/// Liveness of a node, as iceoryx2 sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeStatus {
    /// Its process holds the node's monitor lock.
    Alive,
    /// Its process is gone without cleaning up; [`Session::cleanup_dead_nodes`] removes it.
    Dead,
    /// We may not inspect it (another user).
    Inaccessible,
    /// Its files are inconsistent (half created or half removed).
    Undefined,
}

/// One node of the run, for the supervisor's process bookkeeping.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// Node name given to [`Session::open`] (empty if unreadable).
    pub name: String,
    /// Process id, when the node's details are readable.
    pub pid: Option<u32>,
    /// Alive, dead, ...
    pub status: NodeStatus,
}

impl NodeInfo {
    /// Convenience for `status == NodeStatus::Alive`.
    pub fn alive(&self) -> bool {
        self.status == NodeStatus::Alive
    }
}

/// One process's handle on a run: owns the iceoryx2 node; creates typed senders/receivers.
///
/// Not `Send` in practice (its ports are not): open it on the thread that uses it.
/// Dropping it removes the node and, once all ports are dropped too, this process's
/// iceoryx2 files (except the run's shared management segment; see
/// [`remove_prefix_files`](crate::remove_prefix_files)).
pub struct Session {
    // Field order matters only for Drop; ports hold their own references to the node state.
    node: Node<ipc::Service>,
    config: Config,
    prefix: String,
    node_name: String,
    /// CLOCK_MONOTONIC ns when [`Session::open`] began and when its node existed, for the
    /// run's start-up breakdown.
    joined_ns: (u64, u64),
}

impl std::fmt::Debug for Session {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Session")
            .field("prefix", &self.prefix)
            .field("node_name", &self.node_name)
            .finish_non_exhaustive()
    }
}

/// The iceoryx2 config of a run, built in code so no config file on the machine can change
/// it: default settings with the run's prefix (which isolates concurrent runs: every file of
/// the run starts with it) under this user's private root (created if missing; refused if
/// unsafe, see [`ensure_private_dir`](crate::ensure_private_dir)).
pub(crate) fn run_config(prefix: &str) -> Result<Config> {
    let prefix = normalize_prefix(prefix)?;
    let root = prepare_root()?;
    let mut config = Config::default();
    config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| IpcError::InvalidName {
        what: "prefix",
        value: prefix.clone(),
        reason: format!("{e:?}"),
    })?;
    let root_text = root.to_string_lossy();
    let root_path = Path::new(root_text.as_bytes()).map_err(|e| IpcError::InvalidName {
        what: "iceoryx2 root",
        value: root_text.to_string(),
        reason: format!("{e:?}"),
    })?;
    config.global.set_root_path(&root_path);
    // Dead nodes are cleaned when a node is created or dropped and when a service is opened
    // (all iceoryx2 defaults, restated because the supervisor's restart logic relies on them).
    config.global.node.cleanup_dead_nodes_on_creation = true;
    config.global.node.cleanup_dead_nodes_on_destruction = true;
    config.global.service.cleanup_dead_nodes_on_open = true;
    Ok(config)
}

impl Session {
    /// Joins run `prefix` as node `node_name` (e.g. `"plant"`, `"controller#2"`).
    ///
    /// `prefix` must satisfy [`validate_prefix`](crate::validate_prefix); a trailing `_` is
    /// added if missing. Creating the node also cleans up dead nodes of the same run.
    /// From here on SIGINT/SIGTERM no longer terminate the process; poll
    /// [`Session::termination_requested`].
    pub fn open(prefix: &str, node_name: &str) -> Result<Session> {
        let t_join = crate::monotonic_ns();
        log_bridge::install();
        let config = run_config(prefix)?;
        let prefix = normalize_prefix(prefix)?;
        let name = NodeName::new(node_name).map_err(|e| IpcError::InvalidName {
            what: "node name",
            value: node_name.to_owned(),
            reason: format!("{e:?}"),
        })?;
        precreate_global_mgmt(&prefix)?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<ipc::Service>()
            .map_err(|e| IpcError::NodeCreation {
                node: node_name.to_owned(),
                prefix: prefix.clone(),
                reason: format!("{e:?}"),
            })?;
        signals::install();
        tighten_after_node_creation(&prefix, &iceoryx2_root())?;
        let t_node = crate::monotonic_ns();
        tracing::debug!(%prefix, node = node_name, "iceoryx2 session opened");
        Ok(Session {
            node,
            config,
            prefix,
            node_name: node_name.to_owned(),
            joined_ns: (t_join, t_node),
        })
    }

    /// CLOCK_MONOTONIC ns when [`Session::open`] began, and when the node existed (what a
    /// loop process reports in its `ReadySample`).
    pub fn joined_ns(&self) -> (u64, u64) {
        self.joined_ns
    }

    /// The normalised run prefix (ends with `_`), for logs and cleanup.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// The node name given to [`Session::open`].
    pub fn node_name(&self) -> &str {
        &self.node_name
    }

    /// Publisher of `T` on its own service (`T::SPEC`).
    pub fn sender<T: Topic>(&self) -> Result<Sender<T>> {
        self.sender_on(&T::SPEC)
    }

    /// Subscriber of `T` with the service's default buffer and no history.
    pub fn receiver<T: Topic>(&self) -> Result<Receiver<T>> {
        self.receiver_on(&T::SPEC, ReceiverOptions::default())
    }

    /// Subscriber of `T` with `buffer` samples (capped at the service maximum), e.g.
    /// [`RECORDER_BUFFER`](crate::RECORDER_BUFFER) for the recorder.
    pub fn receiver_with_buffer<T: Topic>(&self, buffer: usize) -> Result<Receiver<T>> {
        self.receiver_on(
            &T::SPEC,
            ReceiverOptions {
                buffer_size: Some(buffer),
                ..Default::default()
            },
        )
    }

    /// Subscriber of `T` without wake-ups (see [`Poller`]) with `buffer` samples, e.g.
    /// [`RECORDER_BUFFER`](crate::RECORDER_BUFFER) for the recorder.
    pub fn poller<T: Topic>(&self, buffer: usize) -> Result<Poller<T>> {
        let service = self.open_pubsub::<T>(&T::SPEC)?;
        Poller::new(
            &T::SPEC,
            ReceiverOptions {
                buffer_size: Some(buffer),
                ..Default::default()
            },
            &service,
        )
    }

    /// A [`Session::poller`] that also receives the newest `history` samples published
    /// before it connected (e.g. the last applied command, for a restarted controller).
    pub fn poller_with_history<T: Topic>(
        &self,
        buffer: usize,
        history: usize,
    ) -> Result<Poller<T>> {
        let service = self.open_pubsub::<T>(&T::SPEC)?;
        Poller::new(
            &T::SPEC,
            ReceiverOptions {
                buffer_size: Some(buffer),
                history,
            },
            &service,
        )
    }

    /// Publisher of any payload on any service spec (benches, tests, future services).
    pub fn sender_on<T: Payload>(&self, spec: &ServiceSpec) -> Result<Sender<T>> {
        let service = self.open_pubsub::<T>(spec)?;
        let event = self.open_event(spec)?;
        Sender::new(spec.name, &service, &event)
    }

    /// Subscriber of any payload on any service spec, with explicit options.
    pub fn receiver_on<T: Payload>(
        &self,
        spec: &ServiceSpec,
        options: ReceiverOptions,
    ) -> Result<Receiver<T>> {
        let service = self.open_pubsub::<T>(spec)?;
        let event = self.open_event(spec)?;
        Receiver::new(spec, options, &service, &event)
    }

    fn service_name(name: &'static str) -> Result<ServiceName> {
        ServiceName::new(name).map_err(|e| IpcError::InvalidName {
            what: "service name",
            value: name.to_owned(),
            reason: format!("{e:?}"),
        })
    }

    fn version_verifier(service: &'static str) -> Result<AttributeVerifier> {
        let err = |e: String| IpcError::ServiceOpen {
            service,
            reason: format!("cannot build the payload-version attribute: {e}"),
        };
        let key = VERSION_KEY.try_into().map_err(|e| err(format!("{e:?}")))?;
        let value = PAYLOAD_VERSION
            .to_string()
            .as_str()
            .try_into()
            .map_err(|e| err(format!("{e:?}")))?;
        AttributeVerifier::new()
            .require(&key, &value)
            .map_err(|e| err(format!("{e:?}")))
    }

    fn open_pubsub<T: Payload>(
        &self,
        spec: &ServiceSpec,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>>
    {
        let name = Self::service_name(spec.name)?;
        let verifier = Self::version_verifier(spec.name)?;
        retry_transient(
            spec.name,
            || {
                self.node
                    .service_builder(&name)
                    .publish_subscribe::<T>()
                    .enable_safe_overflow(true)
                    .subscriber_max_buffer_size(spec.subscriber_max_buffer_size)
                    .subscriber_max_borrowed_samples(2)
                    .history_size(spec.history_size)
                    .max_publishers(spec.max_publishers)
                    .max_subscribers(spec.max_subscribers)
                    .max_nodes(spec.max_nodes)
                    .open_or_create_with_attributes(&verifier)
            },
            pubsub_transient,
        )
    }

    fn open_event(
        &self,
        spec: &ServiceSpec,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>> {
        let name = Self::service_name(spec.event_name)?;
        let verifier = Self::version_verifier(spec.event_name)?;
        // One notifier per publisher and one listener per subscriber, plus slack for ports of
        // dead nodes that are not yet cleaned.
        retry_transient(
            spec.event_name,
            || {
                self.node
                    .service_builder(&name)
                    .event()
                    .max_notifiers(spec.max_publishers * 2)
                    .max_listeners(spec.max_subscribers * 2)
                    .max_nodes(spec.max_nodes)
                    .open_or_create_with_attributes(&verifier)
            },
            event_transient,
        )
    }

    /// True once SIGINT/SIGTERM reached the process (sticky; see [`crate::termination_requested`]).
    pub fn termination_requested(&self) -> bool {
        signals::termination_requested()
    }

    /// Nodes of this run (this prefix only), alive or not.
    pub fn list_nodes(&self) -> Result<Vec<NodeInfo>> {
        list_nodes_with(&self.config)
    }

    /// Whether a node called `name` of this run is alive, e.g. a child checking its supervisor.
    pub fn node_alive(&self, name: &str) -> Result<bool> {
        Ok(self
            .list_nodes()?
            .iter()
            .any(|n| n.alive() && n.name == name))
    }

    /// Removes the resources (ports, connections, files) of every dead node of the run, so
    /// that a restarted process can take its slot. Returns how many nodes were cleaned.
    pub fn cleanup_dead_nodes(&self) -> Result<usize> {
        let state = self.node.blocking_cleanup_dead_nodes(CLEANUP_WAIT);
        if state.failed_cleanups > 0 {
            tracing::warn!(
                failed = state.failed_cleanups,
                cleaned = state.cleanups,
                prefix = %self.prefix,
                "some dead iceoryx2 nodes could not be cleaned up"
            );
        }
        Ok(state.cleanups as usize)
    }
}

/// How long [`retry_transient`] keeps retrying a service that another process is creating
/// or removing; creating one takes well under a millisecond on an idle host, so a second
/// covers a heavily loaded one without hiding a real fault for long.
pub(crate) const SERVICE_OPEN_PATIENCE: Duration = Duration::from_secs(1);

/// First pause between attempts; doubles up to [`SERVICE_OPEN_MAX_PAUSE`].
const SERVICE_OPEN_FIRST_PAUSE: Duration = Duration::from_micros(200);
const SERVICE_OPEN_MAX_PAUSE: Duration = Duration::from_millis(50);

/// Runs `attempt` (an iceoryx2 open-or-create) until it succeeds, fails for a reason that
/// `transient` does not call passing, or [`SERVICE_OPEN_PATIENCE`] is spent.
///
/// Why: open-or-create is not atomic across processes. When two processes of a run open a
/// new service at once, one creates it while the other finds its files half written
/// ("does not exist", "being created", "corrupted" while the creator is still at work, or
/// "system in flux"); a retry a moment later opens the finished service.
fn retry_transient<R, E: std::fmt::Debug>(
    service: &'static str,
    mut attempt: impl FnMut() -> std::result::Result<R, E>,
    transient: fn(&E) -> bool,
) -> Result<R> {
    let started = std::time::Instant::now();
    let mut pause = SERVICE_OPEN_FIRST_PAUSE;
    loop {
        match attempt() {
            Ok(r) => return Ok(r),
            Err(e) if transient(&e) && started.elapsed() < SERVICE_OPEN_PATIENCE => {
                tracing::debug!(service, reason = ?e, "service in flux; retrying");
                std::thread::sleep(pause);
                pause = (pause * 2).min(SERVICE_OPEN_MAX_PAUSE);
            }
            Err(e) if transient(&e) => {
                return Err(IpcError::ServiceOpen {
                    service,
                    reason: format!(
                        "still being created or removed by another process after {:.1} s ({e:?})",
                        SERVICE_OPEN_PATIENCE.as_secs_f64()
                    ),
                })
            }
            Err(e) => {
                return Err(IpcError::ServiceOpen {
                    service,
                    reason: format!("{e:?}"),
                })
            }
        }
    }
}

/// The outcomes of a publish-subscribe open-or-create that a concurrent creator or remover
/// causes and that a retry resolves.
fn pubsub_transient(e: &PublishSubscribeOpenOrCreateError) -> bool {
    use PublishSubscribeCreateError as C;
    use PublishSubscribeOpenError as O;
    use PublishSubscribeOpenOrCreateError as E;
    matches!(
        e,
        E::SystemInFlux
            | E::PublishSubscribeOpenError(
                O::DoesNotExist
                    | O::Interrupt
                    | O::ServiceInCorruptedState
                    | O::HangsInCreation
                    | O::IsMarkedForDestruction
            )
            | E::PublishSubscribeCreateError(
                C::AlreadyExists
                    | C::Interrupt
                    | C::IsBeingCreatedByAnotherInstance
                    | C::HangsInCreation
                    | C::ServiceInCorruptedState
            )
    )
}

/// As [`pubsub_transient`], for event services.
fn event_transient(e: &EventOpenOrCreateError) -> bool {
    use EventCreateError as C;
    use EventOpenError as O;
    use EventOpenOrCreateError as E;
    matches!(
        e,
        E::SystemInFlux
            | E::EventOpenError(
                O::DoesNotExist | O::Interrupt | O::ServiceInCorruptedState | O::HangsInCreation
            )
            | E::EventCreateError(
                C::AlreadyExists
                    | C::Interrupt
                    | C::IsBeingCreatedByAnotherInstance
                    | C::ServiceInCorruptedState
            )
    )
}

/// Lists the nodes of run `prefix` without joining it (the supervisor after its session is
/// gone, or a tool).
pub fn list_nodes(prefix: &str) -> Result<Vec<NodeInfo>> {
    log_bridge::install();
    list_nodes_with(&run_config(prefix)?)
}

/// Cleans up the dead nodes of run `prefix` without joining it; returns how many.
pub fn cleanup_dead_nodes(prefix: &str) -> Result<usize> {
    log_bridge::install();
    let config = run_config(prefix)?;
    let mut dead = Vec::new();
    Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::NodeList {
        reason: format!("{e:?}"),
    })?;
    let mut cleaned = 0;
    for view in dead {
        match view.blocking_remove_stale_resources(CLEANUP_WAIT) {
            Ok(()) => cleaned += 1,
            Err(e) => tracing::warn!(reason = ?e, "dead iceoryx2 node could not be cleaned up"),
        }
    }
    Ok(cleaned)
}

fn list_nodes_with(config: &Config) -> Result<Vec<NodeInfo>> {
    let mut out = Vec::new();
    Node::<ipc::Service>::list(config, |state| {
        let info = |details: &Option<iceoryx2::node::NodeDetails>, status| NodeInfo {
            name: details
                .as_ref()
                .map(|d| d.name().as_str().to_owned())
                .unwrap_or_default(),
            pid: details
                .as_ref()
                .and_then(|d| u32::try_from(d.process_id().value()).ok()),
            status,
        };
        out.push(match &state {
            NodeState::Alive(v) => info(v.details(), NodeStatus::Alive),
            NodeState::Dead(v) => info(v.details(), NodeStatus::Dead),
            NodeState::Inaccessible(_) => info(&None, NodeStatus::Inaccessible),
            NodeState::Undefined(_) => info(&None, NodeStatus::Undefined),
        });
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::NodeList {
        reason: format!("{e:?}"),
    })?;
    Ok(out)
}
