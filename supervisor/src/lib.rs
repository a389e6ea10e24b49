//! The ASV loop's supervisor library: scenario files, the in-process simulation, the log format
//! and the metrics. The binaries in `src/bin` and `src/main.rs` are thin layers over it.

pub mod bench;
pub mod children;
pub mod compare;
pub mod metrics;
pub mod node;
pub mod output;
pub mod record;
pub mod registry;
pub mod report;
pub mod run;
pub mod scenario;
pub mod sim;
pub mod swap;
pub mod tick;
pub mod wire;
