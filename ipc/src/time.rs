//! CLOCK_MONOTONIC as plain nanoseconds.
//!
//! `std::time::Instant` cannot cross a process boundary, but on Linux it reads the same
//! CLOCK_MONOTONIC that every process on the machine shares. Time stamps in samples and the
//! run's absolute tick deadlines (`t0 + k * period`) are therefore `u64` nanoseconds of that
//! clock, read here.

use std::time::{Duration, Instant};

use crate::error::{IpcError, Result};
use crate::signals;

/// CLOCK_MONOTONIC now, in ns. Comparable across processes of the same boot.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    debug_assert_eq!(
        rc, 0,
        "invariant: clock_gettime(CLOCK_MONOTONIC) cannot fail"
    );
    (ts.tv_sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(ts.tv_nsec as u64)
}

/// Converts a `std` deadline into CLOCK_MONOTONIC ns, so callers holding an `Instant` can use
/// the ns-based waits. Past instants map to "now".
pub fn instant_to_monotonic_ns(deadline: Instant) -> u64 {
    let now_ns = monotonic_ns();
    let ahead = deadline.saturating_duration_since(Instant::now());
    now_ns.saturating_add(ahead.as_nanos().min(u64::MAX as u128) as u64)
}

/// `Duration` to ns, saturating, for deadline arithmetic.
pub(crate) fn duration_ns(d: Duration) -> u64 {
    d.as_nanos().min(u64::MAX as u128) as u64
}

pub(crate) fn ns_to_timespec(ns: u64) -> libc::timespec {
    libc::timespec {
        tv_sec: (ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (ns % 1_000_000_000) as libc::c_long,
    }
}

/// Sleeps until the absolute CLOCK_MONOTONIC time `deadline_ns` (clock_nanosleep with
/// TIMER_ABSTIME), so periodic loops paced on `t0 + k * period` do not drift.
///
/// Other signals resume the sleep; a SIGINT/SIGTERM not yet seen through
/// [`termination_requested`](crate::termination_requested) ends it with
/// [`IpcError::TerminationRequested`] (within [`SIGNAL_LATENCY`](crate::SIGNAL_LATENCY)).
pub fn sleep_until_ns(deadline_ns: u64) -> Result<()> {
    loop {
        // Sleep in slices so a termination signal delivered to another thread is noticed.
        let now = monotonic_ns();
        if now >= deadline_ns {
            return Ok(());
        }
        let until = deadline_ns.min(now.saturating_add(signals::POLL_SLICE_NS));
        let ts = ns_to_timespec(until);
        // SAFETY: `ts` is a valid timespec; the remainder pointer may be null with ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        match rc {
            0 | libc::EINTR => {
                if signals::new_termination_signal() {
                    return Err(IpcError::TerminationRequested);
                }
            }
            e => {
                return Err(IpcError::Wait {
                    service: "clock_nanosleep",
                    reason: std::io::Error::from_raw_os_error(e).to_string(),
                })
            }
        }
    }
}

/// The first middle of a tick, `t0 + period/2 + n·period`, at or after `not_before` (all
/// CLOCK_MONOTONIC ns): when a process that only watches the loop (the recorder, the
/// reference generator) wakes in realtime, so that it never competes for a core with the
/// plant and the controller, which both run at `t_k`. Before `t0`: the middle of tick 0.
pub fn next_mid_tick_ns(t0: u64, period: u64, not_before: u64) -> u64 {
    let first = t0.saturating_add(period / 2);
    if not_before <= first || period == 0 {
        return first.max(not_before);
    }
    let n = (not_before - first).div_ceil(period);
    first.saturating_add(n.saturating_mul(period))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mid_tick_wake_ups_are_locked_to_the_tick_phase() {
        let (t0, p) = (1_000, 100);
        assert_eq!(
            next_mid_tick_ns(t0, p, 0),
            1_050,
            "before t0: the middle of tick 0"
        );
        assert_eq!(next_mid_tick_ns(t0, p, 1_050), 1_050, "exactly at a middle");
        assert_eq!(next_mid_tick_ns(t0, p, 1_051), 1_150);
        assert_eq!(next_mid_tick_ns(t0, p, 1_149), 1_150);
        assert_eq!(next_mid_tick_ns(t0, p, 5_432), 5_450);
        assert_eq!(
            next_mid_tick_ns(t0, 0, 7),
            1_000,
            "no period: not before t0"
        );
        assert_eq!(next_mid_tick_ns(u64::MAX - 10, p, u64::MAX), u64::MAX);
    }

    #[test]
    fn monotonic_matches_instant_and_sleep_is_absolute() {
        let a = monotonic_ns();
        let i = Instant::now();
        sleep_until_ns(a + 2_000_000).expect("sleep");
        let b = monotonic_ns();
        assert!(b >= a + 2_000_000);
        assert!(i.elapsed() >= Duration::from_millis(2));
        let d = instant_to_monotonic_ns(Instant::now() + Duration::from_millis(5));
        let now = monotonic_ns();
        assert!(d > now + 4_000_000 && d < now + 6_000_000);
        // past deadlines return at once
        sleep_until_ns(0).expect("past deadline");
    }
}
