//! The offline tools over finished run folders: the report and its figures (`report/`),
//! `compare`, `replay`, `export`, `tune`, `study` and `bench` (which starts live runs only
//! through [`crate::live::run`]'s public API and lists sessions through the registry). They
//! read a folder only through the run folder's formats (`asv_run_folder`) and the metrics
//! ([`crate::metrics`]), never the live loop's internals.

pub mod bench;
pub mod compare;
pub mod export;
pub mod replay;
pub mod report;
pub mod study;
pub mod tune;
