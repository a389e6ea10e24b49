"""asv-node for Python: controllers for the ASV loop, hot-swappable into the Rust processes
over the same iceoryx2 shared memory.

A controller is a class with a `step` method (see `Controller`) and a `main` of two lines:

    import sys, asv_node

    class MyLaw(asv_node.Controller):
        name = "my-law"
        def __init__(self, scenario): ...
        def step(self, input): return asv_node.Command(tau=(0.0, 0.0, 0.0))
        def resume(self, input, tau_applied): ...

    if __name__ == "__main__":
        sys.exit(asv_node.run_controller(MyLaw))

- `samples`: every iceoryx2 payload as a ctypes structure, generated from the Rust types,
  and every service with its QoS.
- `run_controller`: the lockstep and realtime loops, standby, take-over, hand-over and
  termination (the protocol of docs/controller-protocol.md).
"""

from . import samples
from .law import (
    Command,
    ControlInput,
    Controller,
    HANDOVER_CAPACITY,
    Handover,
    PidState,
    Predecessor,
    is_valid_name,
    layout_id,
    ssa,
    tracking_error,
)
from .runtime import run_controller
from .scenario import BadInput, Scenario, ScenarioError

__all__ = [
    "BadInput",
    "Command",
    "ControlInput",
    "Controller",
    "HANDOVER_CAPACITY",
    "Handover",
    "PidState",
    "Predecessor",
    "Scenario",
    "ScenarioError",
    "is_valid_name",
    "layout_id",
    "run_controller",
    "samples",
    "ssa",
    "tracking_error",
]
