//! SIGINT/SIGTERM, and SIGHUP, as a sticky, process-wide flag.
//!
//! iceoryx2 installs its own handlers for SIGINT, SIGTERM and a few more signals the first
//! time it needs its signal machinery (every shared-memory segment it zeroes does), so from
//! the first [`Session`](crate::Session) on those signals no longer kill the process: loops
//! must poll [`termination_requested`]. iceoryx2 remembers only the *last* signal and resets
//! it on every read, so we latch the answer here: once true, always true.
//!
//! SIGHUP (a closed terminal, a dropped SSH session) is not among iceoryx2's: its default
//! action would end the process at once and lose the run's log. [`install`] gives it a
//! handler of ours that asks for termination the same way, so a hang-up stops a run as
//! Ctrl-C does; [`hangup_received`] tells the two apart for the exit code (129, not 130).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Once;

use iceoryx2_bb_posix::signal::SignalHandler;

/// Longest single sleep of a blocking wait, so that a termination signal delivered to
/// another thread is noticed within this time.
pub(crate) const POLL_SLICE_NS: u64 = 50_000_000;

/// Upper bound on how long a blocking wait or sleep of this crate takes to notice
/// SIGINT/SIGTERM/SIGHUP, whichever thread the signal was delivered to.
pub const SIGNAL_LATENCY: std::time::Duration = std::time::Duration::from_nanos(POLL_SLICE_NS);

static TERMINATION: AtomicBool = AtomicBool::new(false);
/// Set by the SIGHUP handler (an atomic store: async-signal-safe).
static HANGUP: AtomicBool = AtomicBool::new(false);
/// The hang-up has been latched into [`TERMINATION`] (so it is not "new" again).
static HANGUP_LATCHED: AtomicBool = AtomicBool::new(false);

/// True once SIGINT, SIGTERM or SIGHUP has reached this process (after the handlers were
/// installed, i.e. after the first `Session::open`). Cheap (atomics and an uncontended
/// mutex); call it once per loop iteration.
pub fn termination_requested() -> bool {
    if TERMINATION.load(Ordering::Relaxed) {
        return true;
    }
    new_termination_signal()
}

/// True once SIGHUP has reached this process (after `Session::open`): the run was ended by a
/// hang-up rather than by SIGINT or SIGTERM.
pub fn hangup_received() -> bool {
    HANGUP.load(Ordering::Relaxed)
}

/// True if a SIGINT/SIGTERM/SIGHUP arrived since iceoryx2's signal state (and ours) was last
/// read (latching it). Blocking waits use it after EINTR, so that they abort for a *new*
/// termination signal but keep working for a process that is already shutting down on
/// purpose.
pub(crate) fn new_termination_signal() -> bool {
    let hangup = HANGUP.load(Ordering::Relaxed) && !HANGUP_LATCHED.swap(true, Ordering::Relaxed);
    if SignalHandler::termination_requested() || hangup {
        TERMINATION.store(true, Ordering::Relaxed);
        return true;
    }
    false
}

extern "C" fn on_hangup(_signal: libc::c_int) {
    HANGUP.store(true, Ordering::Relaxed);
}

/// Installs iceoryx2's handlers now (idempotent) instead of at some later shared-memory
/// allocation, so SIGINT/SIGTERM behave the same from `Session::open` on; and ours for
/// SIGHUP, without `SA_RESTART`, so that a blocking wait sees EINTR as it does for the others.
pub(crate) fn install() {
    let _ = termination_requested();
    static HANGUP_HANDLER: Once = Once::new();
    HANGUP_HANDLER.call_once(|| {
        // SAFETY: sigaction_t is plain data; the handler only stores to an atomic.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_hangup as *const () as libc::sighandler_t;
            libc::sigemptyset(&mut action.sa_mask);
            if libc::sigaction(libc::SIGHUP, &action, std::ptr::null_mut()) != 0 {
                tracing::warn!(
                    "SIGHUP keeps its default action: {}",
                    std::io::Error::last_os_error()
                );
            }
        }
    });
}
