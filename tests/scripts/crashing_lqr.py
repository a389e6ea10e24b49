#!/usr/bin/env python3
"""A test fixture, not an example: the numpy LQR of `examples/python/lqr_controller.py`
(integral action on, as its defaults have it) that SIGKILLs itself when it is about to
command tick 150 in its first life, the one that commanded from tick 0. The restarted
instance (the supervisor starts the same script again) takes over at tick 150, not 0, so
it does not fail again: the Python counterpart of the Rust controllers' test-only
`ASV_TEST_FAULT=crash-at=150`, which the shipped runtime deliberately lacks.

`tests/python.rs` runs it in lockstep
(`a_lockstep_crash_of_the_python_lqr_continues_its_integral_the_same_way_twice`).
"""

import os
import signal
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples" / "python"))

import asv_node  # noqa: E402
from lqr_controller import LqrLaw  # noqa: E402

#: The tick the first life dies at, before it commands it (as `crash-at=150`).
CRASH_AT = 150


class CrashingLqr(LqrLaw):
    def __init__(self, scenario):
        super().__init__(scenario)
        self.first_tick = None

    def step(self, input):
        if self.first_tick is None:
            self.first_tick = input.k
        if self.first_tick == 0 and input.k == CRASH_AT:
            os.kill(os.getpid(), signal.SIGKILL)
        return super().step(input)


if __name__ == "__main__":
    sys.exit(asv_node.run_controller(CrashingLqr))
