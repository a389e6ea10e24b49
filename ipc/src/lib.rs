//! `asv-ipc`: every iceoryx2 detail of the ASV loop, behind a small typed API.
//!
//! The plant, controller, reference and supervisor processes exchange `#[repr(C)]` samples
//! ([`samples`]) over iceoryx2 zero-copy shared memory. This crate owns the iceoryx2 config
//! (built in code, per-run [prefix](unique_prefix)), the service names and QoS ([`spec`]),
//! publishers paired with event notifiers ([`Sender`]), subscribers paired with listeners and
//! the tick-path wait strategies ([`Receiver`]), SIGINT/SIGTERM handling
//! ([`termination_requested`]), dead-node cleanup and removal of a run's files
//! ([`remove_prefix_files`]). No other crate of the project names iceoryx2.
//!
//! ```no_run
//! use asv_ipc::{samples::StateSample, unique_prefix, Session};
//! use std::time::Duration;
//!
//! let prefix = unique_prefix("asv");
//! let plant = Session::open(&prefix, "plant")?;
//! let ctrl = Session::open(&prefix, "controller")?;
//! let tx = plant.sender::<StateSample>()?;
//! let rx = ctrl.receiver::<StateSample>()?;
//! tx.send(StateSample { k: 0, ..Default::default() })?;
//! assert_eq!(rx.recv_blocking(Duration::from_millis(10))?.map(|s| s.k), Some(0));
//! # Ok::<(), asv_ipc::IpcError>(())
//! ```
//!
//! ## iceoryx2 0.10 behaviour this crate hides or relies on
//!
//! - **Config in code.** `Session::open` starts from `Config::default()` and sets only
//!   `global.prefix` and the root; no `iceoryx2.toml` on the machine is read (that happens
//!   only through `Config::global_config()`, which is never used). The root is per user,
//!   `/dev/shm/ix2-<uid>/` ([`iceoryx2_root`], on tmpfs: iceoryx2 fsyncs its static files), so one user's files never block another's.
//! - **Permissions.** iceoryx2 would make a run's `global_mgmt` segment 0666 and its
//!   folders 0750; `Session::open` creates the segment 0600 first and closes the folders, so
//!   every file of a run is owner-only (see [`owner_only_umask`] and the `permissions`
//!   module).
//! - **Signals.** iceoryx2 installs handlers for SIGINT, SIGTERM (and SIGQUIT, SIGTSTP,
//!   SIGUSR1, ...) on first use; they then no longer kill or stop the process. Poll
//!   [`termination_requested`]; a supervisor stops children with SIGTERM, then SIGKILL after
//!   a grace period. Do not combine with the `ctrlc` crate: whichever installs last wins.
//! - **Waiting.** `Listener::timed_wait` sleeps via `SO_RCVTIMEO` (rounded to scheduler
//!   ticks, 5-12 ms measured for a 50 µs timeout; below 1 µs it blocks forever), so
//!   [`Receiver`] sleeps in `ppoll` on the listener's descriptor instead.
//! - **History.** A subscriber receives the publisher's whole history by default; ours ask
//!   for none unless [`ReceiverOptions::history`] says so.
//! - **QoS must match.** A service opened with larger limits than it was created with fails
//!   to open, so all QoS lives in [`spec`]; the payload version is a service attribute.
//! - **Files.** A clean exit leaves the run's `global_mgmt` segment in `/dev/shm`; a
//!   killed process leaves everything. See [`remove_prefix_files`].

mod error;
pub mod layout;
mod log_bridge;
mod permissions;
pub mod pingpong;
mod prefix;
mod receiver;
pub mod samples;
mod sender;
mod session;
mod signals;
pub mod spec;
mod stale;
mod time;

pub use error::{IpcError, Result};
pub use permissions::{ensure_private_dir, iceoryx2_root, owner_only_umask};
pub use prefix::{
    parse_unique_prefix, prefix_files, remove_prefix_files, unique_prefix, validate_prefix,
    MAX_PREFIX_LEN,
};
pub use receiver::{wait_any, Poller, Receiver, ReceiverOptions, Waitable, MAX_WAIT_ANY};
pub use samples::PAYLOAD_VERSION;
pub use sender::Sender;
pub use session::{cleanup_dead_nodes, list_nodes, NodeInfo, NodeStatus, Session, VERSION_KEY};
pub use signals::{hangup_received, termination_requested, SIGNAL_LATENCY};
pub use spec::{Payload, ServiceSpec, Topic, RECORDER_BUFFER, RECORDER_LEAD};
pub use stale::{remove_stale_runs, StaleRun};
pub use time::{instant_to_monotonic_ns, monotonic_ns, next_mid_tick_ns, sleep_until_ns};
