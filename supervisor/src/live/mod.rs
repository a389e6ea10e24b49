//! Supervising a live run: starting and reaping the loop's processes (`run/`, `children`,
//! `reaper`), the session registry `asv status` and `asv swap` find runs by (`registry`),
//! hot swaps (`swap`), a stop asked from another terminal (`stop`) and controllers joining from another host (`join`). Nothing here
//! imports the offline tools ([`crate::offline`]); what both need (the run folder's formats,
//! the metrics, the simulation) lives beside them at the crate root.

pub mod children;
pub mod console;
pub mod echo;
pub mod join;
pub mod reaper;
pub mod registry;
pub mod run;
pub mod stop;
pub mod swap;
