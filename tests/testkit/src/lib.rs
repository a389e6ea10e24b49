//! What the tests of the workspace share, in one place so that the copies cannot drift: the
//! counting allocator of the no-allocation tests, the paper's settings read from the shipped
//! scenario, the `log.csv` reader (feature `log`) and the helpers that start and watch
//! processes.
//!
//! A dev-dependency only. A crate's own unit tests cannot use it for that crate's types: they
//! are compiled as a second copy of the crate, and this one links the first.

pub mod alloc;
#[cfg(feature = "log")]
pub mod log;
pub mod paper;
pub mod process;
pub mod python;

pub use alloc::{allocations, CountingAllocator};
