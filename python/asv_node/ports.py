"""What a controller instance reads and writes (`asv_node::controller::ports` in Rust): the
run's services as `IpcPorts`, behind a small interface that the unit tests replace with an
in-memory fake."""

import os

from . import samples
from .ipc import Session, _signals, monotonic_ns

#: How long a controller waits for the supervisor's START, s.
START_TIMEOUT_S = 30.0
#: Ready is repeated this often until START comes, ns.
READY_PERIOD_NS = 20_000_000


def wire_name(name):
    """`name` as the command samples carry it (NUL-padded bytes)."""
    n = samples.ControllerName()
    b = name.encode("ascii")
    n.bytes[: len(b)] = b
    return n


def name_of(wire):
    """A `ControllerName` back as text; None unless it is one `wire_name` makes."""
    b = bytes(wire.bytes)
    end = b.find(b"\0")
    end = len(b) if end < 0 else end
    if end == 0 or any(b[end:]):
        return None
    try:
        return b[:end].decode("utf-8")
    except UnicodeDecodeError:
        return None


class IpcPorts:
    """The iceoryx2 services of a run, as controller instance `epoch` opens them (the same
    services, settings and order as the Rust runtime)."""

    def __init__(self, prefix, epoch, name):
        self.session = Session(prefix, f"controller-{epoch}")
        s = self.session
        # History 1: a restarted instance must see the state the plant is waiting on.
        self.states = s.receiver(samples.STATE, samples.StateSample, history=1)
        # An instance started mid-run needs the references already published.
        self.references = s.receiver(
            samples.REFERENCE,
            samples.ReferenceSample,
            buffer_size=2 * samples.REFERENCE_HISTORY,
            history=samples.REFERENCE_HISTORY,
        )
        self.watch_commands = s.receiver(samples.COMMAND, samples.CommandSample)
        # History 1: the command the plant holds now, even if applied before we connected.
        self.watch_applied = s.poller(samples.APPLIED, samples.AppliedSample, 64, history=1)
        self.commands = s.sender(samples.COMMAND, samples.CommandSample)
        self.ready = s.sender(samples.READY, samples.ReadySample)
        self.control = s.receiver(
            samples.CONTROL, samples.ControlSample, history=samples.CONTROL.history_size
        )
        self.me = samples.ReadySample(
            process=samples.ReadySample.CONTROLLER,
            epoch=epoch,
            pid=os.getpid(),
            name=wire_name(name),
            t_join_ns=s.t_join_ns,
            t_node_ns=s.t_node_ns,
            t_ports_ns=monotonic_ns(),
        )

    def wait_for_start(self):
        """Says ready every 20 ms until START; returns tick 0's CLOCK_MONOTONIC time, ns."""
        give_up = monotonic_ns() + int(START_TIMEOUT_S * 1e9)
        while True:
            self.ready.send(self.me)
            slice_end = monotonic_ns() + READY_PERIOD_NS
            while True:
                c = self.control.recv(0, slice_end, self.terminated)
                if c is None:
                    break
                if c.kind == samples.ControlSample.START:
                    return c.arg
                if c.kind == samples.ControlSample.STOP:
                    raise RuntimeError("stopped by the supervisor before the start")
            if self.terminated():
                raise RuntimeError("terminated before the start")
            if monotonic_ns() > give_up:
                raise RuntimeError(f"no START from the supervisor within {START_TIMEOUT_S:g} s")

    def drain_states(self):
        return self.states.drain()

    def recv_state(self, spin_until_ns, until_ns):
        return self.states.recv(spin_until_ns, until_ns, self.terminated)

    def drain_references(self):
        return self.references.drain()

    def recv_reference(self, spin_until_ns, until_ns):
        return self.references.recv(spin_until_ns, until_ns, self.terminated)

    def drain_watch(self):
        """Other instances' commands and the plant's applied samples, while watching."""
        if self.watch_commands is None:
            return [], []
        return self.watch_commands.drain(), self.watch_applied.drain()

    def watching(self):
        return self.watch_commands is not None

    def stop_watching(self):
        """Closes the watch ports once this instance commands the loop (its own commands'
        notifications would pile up in a listener nobody drains)."""
        for p in (self.watch_commands, self.watch_applied):
            p.close()
        self.watch_commands = None
        self.watch_applied = None

    def send_command(self, sample):
        self.commands.send(sample)

    def heartbeat(self):
        self.ready.send(self.me)

    def stop_requested(self):
        stop = False
        while True:
            c = self.control.try_recv()
            if c is None:
                return stop
            if c.kind == samples.ControlSample.STOP:
                stop = True

    def terminated(self):
        return _signals.requested

    def close(self):
        """Releases every port, then the node, so that the run sees this instance leave
        cleanly (no dead node for the others to clean up)."""
        for attr in (
            "states",
            "references",
            "watch_commands",
            "watch_applied",
            "commands",
            "ready",
            "control",
        ):
            p = getattr(self, attr, None)
            if p is not None:
                p.close()
            setattr(self, attr, None)
        self.session.close()
