//! Whether busy-waiting pays on this host now.
//!
//! The realtime plant spins before each tick (the adaptive wake margin, up to 2 ms) and after
//! publishing `state_k` (waiting for `cmd_k`, up to `--spin-us`). On a quiet host that buys
//! tens of µs. On a host whose CPUs are taken by other work at the same priority (a parallel
//! build beside the run), it does the opposite: the scheduler counts the spin as CPU use, so
//! the spinner loses the wake-up preference a sleeper keeps and waits a whole time slice of
//! the other work, ms, before it runs again. Measured here with a `cargo build -j4` beside a
//! 10 s run: state→cmd p50 1.5–2.5 ms with the spins, 67–77 µs without (`--no-spin`).
//!
//! So the plant watches what the spins cost: its *run delay*, the time it was runnable but
//! not running (`/proc/thread-self/schedstat`, second field). A tick that spun and was kept
//! off the CPU for more than [`CONTENDED_RUN_DELAY_NS`] says the CPU is contended; the plant
//! then stops spinning for 2, 4, … up to [`MAX_HOLD_TICKS`] ticks (sleeping right up to
//! `t_k` and blocking for the command), tries again, and every tick that spins cleanly
//! halves the next hold. The controller sharing the plant's CPU for its few µs of work stays
//! far below the threshold.

use std::fs::File;
use std::os::unix::fs::FileExt;

/// Run delay within one tick above which the tick's spins are taken to have hurt, ns: a
/// tenth of the shortest time slice a CPU-bound neighbour gets (3 ms under EEVDF), far above
/// a co-located peer's turn (the controller computes in µs).
pub const CONTENDED_RUN_DELAY_NS: u64 = 300_000;
/// Longest hold: after this many ticks without spinning the plant tries again (10 s at
/// 10 ms), so a host that quietens down gets the spins back.
pub const MAX_HOLD_TICKS: u64 = 1024;
const MAX_LEVEL: u32 = MAX_HOLD_TICKS.trailing_zeros();

/// Decides, tick by tick, whether the plant spins; fixed-size, nothing allocates.
#[derive(Debug, Clone, Default)]
pub struct SpinGovernor {
    /// Ticks left without spinning.
    hold: u64,
    /// The next hold is `2^level` ticks.
    level: u32,
    /// Ticks that did not spin, in total.
    held_ticks: u64,
    /// Ticks whose spins were found contended.
    contended: u64,
}

impl SpinGovernor {
    /// Whether the next tick spins.
    pub fn spin(&self) -> bool {
        self.hold == 0
    }

    /// The tick is over: whether it spun, and the run delay it suffered, ns.
    pub fn observe(&mut self, spun: bool, run_delay_ns: u64) {
        if !spun {
            self.hold = self.hold.saturating_sub(1);
            self.held_ticks += 1;
        } else if run_delay_ns > CONTENDED_RUN_DELAY_NS {
            self.contended += 1;
            self.level = (self.level + 1).min(MAX_LEVEL);
            self.hold = 1 << self.level;
        } else {
            self.level = self.level.saturating_sub(1);
        }
    }

    /// Ticks that did not spin.
    pub fn held_ticks(&self) -> u64 {
        self.held_ticks
    }

    /// Ticks whose spins were contended.
    pub fn contended_ticks(&self) -> u64 {
        self.contended
    }
}

thread_local! {
    /// This thread's `schedstat`, opened on first use (`None` where the kernel has none).
    static SCHEDSTAT: Option<File> = File::open("/proc/thread-self/schedstat").ok();
}

/// The calling thread's run delay so far, ns: the second field of its `schedstat` (one
/// `pread` of a file opened once per thread; no allocation).
pub fn thread_run_delay_ns() -> Option<u64> {
    SCHEDSTAT.with(|f| {
        let mut buf = [0u8; 96];
        let n = f.as_ref()?.read_at(&mut buf, 0).ok()?;
        parse_run_delay(&buf[..n])
    })
}

/// The second number of `on_cpu_ns run_delay_ns timeslices`.
fn parse_run_delay(text: &[u8]) -> Option<u64> {
    let text = std::str::from_utf8(text).ok()?;
    text.split_ascii_whitespace().nth(1)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quiet_host_keeps_spinning() {
        let mut g = SpinGovernor::default();
        for _ in 0..10_000 {
            assert!(g.spin());
            g.observe(true, 40_000);
        }
        assert_eq!((g.held_ticks(), g.contended_ticks()), (0, 0));
    }

    #[test]
    fn contention_holds_the_spins_longer_each_time_up_to_the_bound() {
        let mut g = SpinGovernor::default();
        let mut holds = Vec::new();
        for _ in 0..13 {
            assert!(g.spin());
            g.observe(true, 2_000_000);
            let mut held = 0;
            while !g.spin() {
                g.observe(false, 0);
                held += 1;
            }
            holds.push(held);
        }
        assert_eq!(
            holds,
            [2, 4, 8, 16, 32, 64, 128, 256, 512, 1024, 1024, 1024, 1024]
        );
        assert_eq!(g.contended_ticks(), 13);
        assert_eq!(g.held_ticks(), holds.iter().sum::<u64>());
    }

    #[test]
    fn clean_spins_shorten_the_next_hold() {
        let mut g = SpinGovernor::default();
        for _ in 0..3 {
            g.observe(true, 1_000_000);
            while !g.spin() {
                g.observe(false, 0);
            }
        }
        // Level 3 (the last hold was 8 ticks); two clean ticks take it to 1, so the next
        // contention holds 4 ticks, not 16.
        g.observe(true, 0);
        g.observe(true, 0);
        g.observe(true, 1_000_000);
        let mut held = 0;
        while !g.spin() {
            g.observe(false, 0);
            held += 1;
        }
        assert_eq!(held, 4);
    }

    #[test]
    fn the_run_delay_is_the_second_field_of_schedstat() {
        assert_eq!(parse_run_delay(b"138709 2565534 2\n"), Some(2_565_534));
        assert_eq!(parse_run_delay(b"138709\n"), None);
        assert_eq!(parse_run_delay(b"x y z"), None);
        // This kernel has it, and it never goes back.
        let a = thread_run_delay_ns().expect("/proc/thread-self/schedstat");
        let b = thread_run_delay_ns().expect("/proc/thread-self/schedstat");
        assert!(b >= a);
    }
}
