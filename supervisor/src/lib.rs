//! The ASV loop's supervisor library: scenario files, the in-process simulation, the log format
//! and the metrics. The binaries in `src/bin` and `src/main.rs` are thin layers over it.

pub mod bench;
pub mod children;
pub mod compare;
pub mod export;
pub mod host;
pub mod join;
pub mod metrics;
pub mod output;
pub mod reaper;
pub mod record;
pub mod registry;
pub mod replay;
pub mod report;
pub mod run;
pub mod run_info;
pub mod shipped;
pub mod sim;
pub mod study;
pub mod swap;
pub mod table;
pub mod tune;
pub mod writeback;

// The scenario, the tick and the wire belong to the node runtime, which the processes share.
/// The node runtime (`asv_node`), under the name the supervisor's modules use for it.
pub use asv_node as node;
pub use asv_node::{scenario, tick, wire};
