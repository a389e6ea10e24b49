//! How the ASV touches files, in one place: a file it is handed (a scenario, a study spec, a
//! run folder's files) is opened without waiting, taken only if it is a regular file and read
//! only up to a limit ([`read`]); a file it writes is written whole under `NAME.partial`, 0600,
//! never through a symbolic link, then renamed ([`atomic`]); a file rewritten while others read
//! it (a registry entry, counters) is replaced the same way under a name of its writer's own. No I/O of the loop goes through
//! here; the node runtime, the run folder's formats and the supervisor all do.

pub mod atomic;
pub mod read;

pub use atomic::{
    commit, create_partial, partial_path, replace_file, write_err, write_file, WriteError, PARTIAL,
};
pub use read::{open_regular, read_bounded, read_text, Links};
