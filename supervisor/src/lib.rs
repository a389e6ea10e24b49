//! The ASV loop's supervisor library: the live run, the in-process simulation, the run folder's
//! formats, the metrics and the offline tools; the scenario, the tick and the wire are the node
//! runtime's (`asv_node`). The binaries in `src/bin` and `src/main.rs` are thin layers over it.

pub mod bench;
pub mod children;
pub mod compare;
pub mod export;
pub mod folder;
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
pub mod shipped;
pub mod sim;
pub mod study;
pub mod swap;
pub mod table;
pub mod tune;
pub mod writeback;
