//! Stopping a running session from another process (`asv stop`): the supervisor gets SIGINT,
//! which it handles as Ctrl-C, and only if its pid is still the process that registered the
//! session (a pid is reused once its process is gone).

use crate::live::registry::SessionInfo;

/// Why a session could not be asked to stop.
#[derive(Debug, thiserror::Error)]
pub enum StopError {
    /// It ended meanwhile (or its pid is another process's now).
    #[error("{0}: no longer running")]
    Gone(String),
    /// The signal could not be sent.
    #[error("{run}: cannot signal pid {pid}: {cause}")]
    Signal {
        /// The run id.
        run: String,
        /// The supervisor's pid.
        pid: u32,
        /// Why.
        cause: std::io::Error,
    },
}

/// Sends SIGINT to `session`'s supervisor, if it is still the process that wrote the entry.
pub fn interrupt(session: &SessionInfo) -> Result<(), StopError> {
    // is_live checks the start time and the executable, and refuses pids that kill(2) would
    // take for process groups.
    let pid = match i32::try_from(session.pid) {
        Ok(p) if session.is_live() => p,
        _ => return Err(StopError::Gone(session.run.clone())),
    };
    // SAFETY: kill has no memory preconditions; pid > 0 names one process.
    if unsafe { libc::kill(pid, libc::SIGINT) } != 0 {
        return Err(StopError::Signal {
            run: session.run.clone(),
            pid: session.pid,
            cause: std::io::Error::last_os_error(),
        });
    }
    Ok(())
}
