"""Whether busy-waiting pays on this host now: the port of `node/src/spin.rs`.

A poll that the scheduler preempts costs more than the wake-up it saves: the poller loses the
preference a sleeper gets and waits out another task's time slice. After each tick that
polled, the runtime reads its thread's run delay (time runnable but not running, the second
field of `/proc/thread-self/schedstat`); above `CONTENDED_RUN_DELAY_NS` the next 2, 4, …
`MAX_HOLD_TICKS` ticks block instead of polling, and each tick that polls cleanly halves the
next hold. docs/realtime.md ("Spins that stop when they hurt") has the measurements.
"""

import os

#: Run delay within one tick above which its polling is taken to have hurt, ns.
CONTENDED_RUN_DELAY_NS = 300_000
#: Longest hold, ticks (10 s at 10 ms): then polling is tried again.
MAX_HOLD_TICKS = 1024
_MAX_LEVEL = MAX_HOLD_TICKS.bit_length() - 1


class SpinGovernor:
    """Decides, tick by tick, whether to poll."""

    def __init__(self):
        self.hold = 0
        self.level = 0
        self.held_ticks = 0
        self.contended_ticks = 0

    def spin(self):
        """Whether the next tick polls."""
        return self.hold == 0

    def observe(self, spun, run_delay_ns):
        """The tick is over: whether it polled, and the run delay it suffered, ns."""
        if not spun:
            self.hold = max(self.hold - 1, 0)
            self.held_ticks += 1
        elif run_delay_ns > CONTENDED_RUN_DELAY_NS:
            self.contended_ticks += 1
            self.level = min(self.level + 1, _MAX_LEVEL)
            self.hold = 1 << self.level
        else:
            self.level = max(self.level - 1, 0)


_schedstat = None


def thread_run_delay_ns():
    """The calling thread's run delay so far, ns (`None` where the kernel has no schedstat).
    The runtime is single-threaded, so one descriptor opened on first use serves every call."""
    global _schedstat
    try:
        if _schedstat is None:
            _schedstat = os.open("/proc/thread-self/schedstat", os.O_RDONLY | os.O_CLOEXEC)
        return parse_run_delay(os.pread(_schedstat, 96, 0))
    except OSError:
        return None


def parse_run_delay(text):
    """The second number of `on_cpu_ns run_delay_ns timeslices`."""
    fields = text.split()
    try:
        return int(fields[1])
    except (IndexError, ValueError):
        return None
