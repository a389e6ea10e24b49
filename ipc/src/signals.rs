//! SIGINT/SIGTERM as a sticky, process-wide flag.
//!
//! iceoryx2 installs its own handlers for SIGINT, SIGTERM and a few more signals the first
//! time it needs its signal machinery (every shared-memory segment it zeroes does), so from
//! the first [`Session`](crate::Session) on those signals no longer kill the process: loops
//! must poll [`termination_requested`]. iceoryx2 remembers only the *last* signal and resets
//! it on every read, so we latch the answer here: once true, always true.

use std::sync::atomic::{AtomicBool, Ordering};

use iceoryx2_bb_posix::signal::SignalHandler;

/// Longest single sleep of a blocking wait, so that a termination signal delivered to
/// another thread is noticed within this time.
pub(crate) const POLL_SLICE_NS: u64 = 50_000_000;

/// Upper bound on how long a blocking wait or sleep of this crate takes to notice
/// SIGINT/SIGTERM, whichever thread the signal was delivered to.
pub const SIGNAL_LATENCY: std::time::Duration = std::time::Duration::from_nanos(POLL_SLICE_NS);

static TERMINATION: AtomicBool = AtomicBool::new(false);

/// True once SIGINT or SIGTERM has reached this process (after iceoryx2's handlers were
/// installed, i.e. after the first `Session::open`). Cheap (an atomic and an uncontended
/// mutex); call it once per loop iteration.
pub fn termination_requested() -> bool {
    if TERMINATION.load(Ordering::Relaxed) {
        return true;
    }
    if SignalHandler::termination_requested() {
        TERMINATION.store(true, Ordering::Relaxed);
        return true;
    }
    false
}

/// True if a SIGINT/SIGTERM arrived since iceoryx2's signal state was last read (latching
/// it). Blocking waits use it after EINTR, so that they abort for a *new* termination signal
/// but keep working for a process that is already shutting down on purpose.
pub(crate) fn new_termination_signal() -> bool {
    if SignalHandler::termination_requested() {
        TERMINATION.store(true, Ordering::Relaxed);
        return true;
    }
    false
}

/// Installs iceoryx2's handlers now (idempotent) instead of at some later shared-memory
/// allocation, so SIGINT/SIGTERM behave the same from `Session::open` on.
pub(crate) fn install() {
    let _ = termination_requested();
}
