"""The controller runtime in Python: `run_controller` turns a `Controller` into a complete
controller process, speaking the loop's protocol (docs/controller-protocol.md) exactly as the
Rust `asv_node::run_controller` does: standby, shadowing, take-over, resume after a failure,
heartbeats, and exit when superseded, stopped or at the end of the run.

`Instance` is a line-by-line port of `node/src/controller/instance.rs`; it reads its ports
through the small interface of `ports.IpcPorts`, so the unit tests drive it with a fake.
"""

import argparse
import ctypes
import os
import signal
import sys
import time

from . import samples
from .ipc import IpcError, _signals, monotonic_ns
from .law import HANDOVER_CAPACITY, ControlInput, Handover, Predecessor, is_valid_name
from .ports import IpcPorts, name_of, wire_name
from .replay import serve as serve_replay
from .scenario import BadInput, Scenario
from .spin import SpinGovernor, thread_run_delay_ns

#: Run control is looked at every this many ticks (as in Rust).
CONTROL_CHECK_TICKS = 16
#: A scheduled standby in lockstep polls at this period, ns.
STANDBY_POLL_NS = 200_000
#: A standby blocks at most this long per look at its ports, ns.
STANDBY_SLICE_NS = 20_000_000
#: Lockstep: spin this long for the next state before blocking, ns.
LOCKSTEP_SPIN_NS = 50_000
#: Polling for a late reference, before blocking, ns.
REFERENCE_SPIN_NS = 20_000
#: Realtime, `--wait hybrid`: poll until this long after t_k, then block, ns.
HYBRID_SPIN_NS = 200_000


def heartbeat_ns(hang_timeout_s):
    """A quarter of the hang timeout, between 1 and 50 ms."""
    return min(max(int(hang_timeout_s * 1e9) // 4, 1_000_000), 50_000_000)


class Exit:
    """Why an instance ended without an error: `final`, `superseded` or `stopped`."""

    def __init__(self, why, tick=None, by=None):
        self.why = why
        self.tick = tick
        self.by = by

    def __repr__(self):
        return f"Exit({self.why!r}, tick={self.tick}, by={self.by})"


class Options:
    """How an instance runs (from its arguments and the scenario)."""

    def __init__(
        self,
        epoch=1,
        activate_at=None,
        lockstep=False,
        no_spin=False,
        wake_early_ns=1_000_000,
        wait="block",
        watchdog_ns=5_000_000_000,
        heartbeat_ns=50_000_000,
        dt=0.01,
    ):
        self.epoch = epoch
        self.activate_at = activate_at
        self.lockstep = lockstep
        self.no_spin = no_spin
        self.wake_early_ns = wake_early_ns
        self.wait = wait
        self.watchdog_ns = watchdog_ns
        self.heartbeat_ns = heartbeat_ns
        self.dt = dt


def handover_from_wire(h):
    """The block of a wire `HandoverState`; `None` when its length is beyond the block."""
    if h.len > HANDOVER_CAPACITY:
        return None
    return Handover(h.layout, h.version, bytes(h.bytes)[: h.len])


def handover_to_wire(h, out):
    """Writes block `h` into the wire `HandoverState` `out`, zeros after its bytes; a block
    that does not fit (a law changed it after building it) raises `ValueError`."""
    h.check()
    out.layout = h.layout
    out.version = h.version
    out.len = len(h.data)
    out._pad = 0
    ctypes.memset(ctypes.addressof(out.bytes), 0, HANDOVER_CAPACITY)
    ctypes.memmove(ctypes.addressof(out.bytes), h.data, len(h.data))


class Clock:
    """CLOCK_MONOTONIC, and sleeping to an absolute time on it."""

    def now_ns(self):
        return monotonic_ns()

    def sleep_until_ns(self, t_ns):
        left = t_ns - monotonic_ns()
        if left > 0:
            time.sleep(left / 1e9)

    def run_delay_ns(self):
        return thread_run_delay_ns() or 0


class _Watch:
    """What an instance keeps of the running loop to take over from."""

    def __init__(self):
        self.last_command = None
        self.last_applied = None
        self.own_applied = False

    def update(self, ports, own, law):
        commands, applied = ports.drain_watch()
        for c in commands:
            if c.epoch != own and (self.last_command is None or c.k >= self.last_command.k):
                self.last_command = c
        for a in applied:
            if a.epoch == own and a.status == samples.AppliedSample.STATUS_APPLIED:
                self.own_applied = True
            if a.source_k != samples.AppliedSample.NO_SOURCE:
                h = handover_from_wire(a.handover)
                if h is not None:
                    law.seed(a.source_k, h)
            self.last_applied = a


class _RefRing:
    """References received so far, by tick (the reference runs ahead in batches)."""

    RING = 4096

    def __init__(self):
        self.slots = [None] * self.RING

    def insert(self, r):
        self.slots[r.k % self.RING] = r

    def get(self, k):
        r = self.slots[k % self.RING]
        return r if r is not None and r.k == k else None

    def span(self):
        ks = [r.k for r in self.slots if r is not None]
        return len(ks), (min(ks) if ks else None), (max(ks) if ks else None)


def _input_of(state, r, dt):
    return ControlInput(
        state.k,
        dt,
        tuple(state.eta),
        tuple(state.nu),
        tuple(r.eta_ref),
        tuple(r.eta_ref_dot),
        tuple(r.eta_ref_ddot),
    )


class Instance:
    """One controller instance: its law, its ports, its clock."""

    def __init__(self, law, ports, clock, opts, log=None):
        self.law = law
        self.name = law.name
        self.wire = wire_name(law.name)
        self.ports = ports
        self.clock = clock
        self.opts = opts
        self.refs = _RefRing()
        self.watch = _Watch()
        self.last_heartbeat_ns = 0
        self.log = log or (lambda msg: None)
        self._sample = samples.CommandSample()
        self.spins = SpinGovernor()

    def run(self):
        """Waits for the start, then runs until the run ends for this instance."""
        t0 = self.ports.wait_for_start()
        period_ns = round(self.opts.dt * 1e9)
        epoch = self.opts.epoch
        active = False
        resyncing = False
        next_k = 0
        opts = self.opts
        polls = not opts.lockstep and opts.wait != "block"
        while True:
            # Polling that is preempted costs more than it saves (asv_node.spin): such a
            # tick blocks instead.
            governed = polls and active
            spin = governed and self.spins.spin()
            delay_before = self.clock.run_delay_ns() if governed else 0
            if spin and opts.wake_early_ns > 0:
                # Wake just before t_k and poll, instead of being woken by the plant.
                self.clock.sleep_until_ns(t0 + next_k * period_ns - opts.wake_early_ns)
            if self.ports.watching() and not active:
                state = self._standby_state()
            else:
                state = self._wait_state(t0, period_ns, next_k, spin or not governed)
            t_receive_state = self.clock.now_ns()
            if state.flags & samples.StateSample.FLAG_FINAL:
                self.log(
                    f"epoch {epoch}: final state received; controller done"
                    f" (spin_contended_ticks={self.spins.contended_ticks}"
                    f" spin_held_ticks={self.spins.held_ticks})"
                )
                return Exit("final")
            waiting_for_its_tick = (
                not active and opts.activate_at is not None and state.k < opts.activate_at
            )
            superseded = state.active_epoch != epoch and (
                active or (state.active_epoch > epoch and not waiting_for_its_tick)
            )
            if superseded:
                self.log(
                    f"epoch {epoch}: superseded by epoch {state.active_epoch} at tick {state.k}; exiting"
                )
                return Exit("superseded", state.k, state.active_epoch)
            k = state.k
            if state.flags & samples.StateSample.FLAG_SKIPPED:
                if t_receive_state - self.last_heartbeat_ns > opts.heartbeat_ns:
                    self.ports.heartbeat()
                    self.last_heartbeat_ns = t_receive_state
                next_k = k + 1
                continue
            if state.active_epoch != epoch:
                # Not ours yet: a standby (it shadows the active controller in realtime).
                if not opts.lockstep:
                    self._shadow(state)
                continue
            if k % CONTROL_CHECK_TICKS == 0 and self.ports.stop_requested():
                self.log(f"epoch {epoch}: stopped by the supervisor")
                return Exit("stopped")
            reference = self._reference(k)
            inp = _input_of(state, reference, opts.dt)
            pinned = None
            if not active or resyncing:
                self.watch.update(self.ports, epoch, self.law)
                if self.watch.own_applied:
                    resyncing = False
                else:
                    # Until the plant has applied one of our commands, take over afresh every
                    # tick, so the first command it applies from us continues what it held.
                    pinned = self._take_over(inp, active)
                    resyncing = True
                if not resyncing:
                    self.ports.stop_watching()
                active = True
            cmd = self.law.step(inp)
            tau = cmd.tau if pinned is None else pinned
            if resyncing:
                self.law.observe(inp)
            t_receive = max(self.clock.now_ns(), t_receive_state)
            self._send(k, tau, cmd.gains, t_receive)
            next_k = k + 1
            if governed:
                self.spins.observe(spin, self.clock.run_delay_ns() - delay_before)

    def _send(self, k, tau, gains, t_receive):
        s = self._sample
        s.k = k
        s.epoch = self.opts.epoch
        s.name = self.wire
        s.tau[:] = tau
        s.gains[:] = gains
        handover_to_wire(self.law.handover(), s.handover)
        s.t_receive_ns = t_receive
        s.t_publish_ns = self.clock.now_ns()
        self.ports.send_command(s)

    def _shadow(self, state):
        """Standby in realtime: follow the active controller and publish what we would
        command (the plant drops it); the supervisor activates a swap after seeing these."""
        for r in self.ports.drain_references():
            self.refs.insert(r)
        r = self.refs.get(state.k)
        if r is None or not self.ports.watching():
            return
        self.watch.update(self.ports, self.opts.epoch, self.law)
        inp = _input_of(state, r, self.opts.dt)
        self.law.observe(inp)
        self._take_over(inp, False)
        cmd = self.law.step(inp)
        self._send(state.k, cmd.tau, cmd.gains, self.clock.now_ns())

    def _take_over(self, inp, announce):
        """Continue from `cmd_{k-1}` of the previous instance when we hold it (a swap), else
        resume from the command the plant applies (a restart); returns the command to send
        when it is pinned to the applied one."""
        k = inp.k
        if k == 0:
            return None
        c = self.watch.last_command
        if c is not None and c.k + 1 == k:
            name = name_of(c.name)
            if name is not None:
                h = handover_from_wire(c.handover) or Handover()
                previous = Predecessor(name, h, tuple(c.tau))
                self.law.take_over(previous, inp)
                if announce:
                    self.log(f"tick {k}: took over from epoch {c.epoch} ({name})")
                return None
        a = self.watch.last_applied
        tau = tuple(a.tau) if a is not None else (0.0, 0.0, 0.0)
        self.law.resume(inp, tau)
        if announce:
            self.log(f"tick {k}: resumed from the applied command {tau}")
        return tau

    def _standby_state(self):
        epoch = self.opts.epoch
        while True:
            states = self.ports.drain_states()
            self.watch.update(self.ports, epoch, self.law)
            if states:
                return states[-1]
            if self.ports.terminated() or self.ports.stop_requested():
                raise RuntimeError("stopped while in standby")
            if self.opts.lockstep and self.opts.activate_at is not None:
                self.clock.sleep_until_ns(self.clock.now_ns() + STANDBY_POLL_NS)
            else:
                s = self.ports.recv_state(0, self.clock.now_ns() + STANDBY_SLICE_NS)
                if s is not None:
                    newer = self.ports.drain_states()
                    self.watch.update(self.ports, epoch, self.law)
                    return newer[-1] if newer else s

    def _wait_state(self, t0, period_ns, k, spin=True):
        opts = self.opts
        start = self.clock.now_ns()
        if opts.no_spin or not spin:
            spin_until = 0
        elif opts.lockstep:
            spin_until = start + LOCKSTEP_SPIN_NS
        else:
            t_k = t0 + k * period_ns
            spin_until = {
                "block": 0,
                "poll": t_k + period_ns // 2,
                "hybrid": t_k + HYBRID_SPIN_NS,
            }[opts.wait]
        give_up = start + opts.watchdog_ns
        first = True
        while True:
            if not first:
                self.ports.heartbeat()
            first = False
            until = min(give_up, self.clock.now_ns() + opts.heartbeat_ns)
            s = self.ports.recv_state(spin_until, until)
            if s is not None:
                if s.k < k:
                    newer = self.ports.drain_states()
                    if newer:
                        s = newer[-1]
                return s
            if self.ports.terminated():
                raise RuntimeError(f"terminated while waiting for state_{k}")
            if self.clock.now_ns() >= give_up and opts.lockstep:
                raise RuntimeError(
                    f"watchdog: no state for tick {k} within {opts.watchdog_ns / 1e9:.1f} s; the plant is gone"
                )

    def _reference(self, k):
        r = self.refs.get(k)
        if r is not None:
            return r
        for r in self.ports.drain_references():
            self.refs.insert(r)
        r = self.refs.get(k)
        if r is not None:
            return r
        give_up = self.clock.now_ns() + self.opts.watchdog_ns
        while True:
            self.ports.heartbeat()
            now = self.clock.now_ns()
            got = self.ports.recv_reference(
                now + REFERENCE_SPIN_NS, min(give_up, now + self.opts.heartbeat_ns)
            )
            if got is not None:
                self.refs.insert(got)
                for r in self.ports.drain_references():
                    self.refs.insert(r)
                r = self.refs.get(k)
                if r is not None:
                    return r
            if self.ports.terminated():
                raise RuntimeError(f"terminated while waiting for ref_{k}")
            if self.clock.now_ns() >= give_up:
                n, lo, hi = self.refs.span()
                raise RuntimeError(
                    f"watchdog: no reference for tick {k} (have {n} between {lo} and {hi}); the reference generator is gone"
                )


class _Parser(argparse.ArgumentParser):
    """Bad arguments exit 2 with one line, as clap does for the Rust processes."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def parse_args(argv=None, prog=None):
    """The arguments the supervisor gives every controller (docs/controller-protocol.md)."""
    p = _Parser(prog=prog, description="An ASV controller process (started by `asv run` or `asv swap`)")
    p.add_argument("--prefix", required=True, help="iceoryx2 prefix of the run")
    p.add_argument("--scenario", required=True, help="scenario file")
    p.add_argument("--duration", type=float, help="run length override, s")
    p.add_argument("--lockstep", action="store_true", help="lockstep mode")
    p.add_argument("--rt-priority", type=int, help="SCHED_FIFO priority to ask for (realtime)")
    p.add_argument("--no-spin", action="store_true", help="never busy-poll")
    p.add_argument("--watchdog", type=float, default=5.0, help="lockstep watchdog, s")
    p.add_argument("--cpu", default="", help="run only on these CPUs (comma-separated)")
    p.add_argument("--epoch", type=int, default=1, help="this instance's epoch")
    p.add_argument("--activate-at", type=int, help="scheduled swap: the tick it becomes active at")
    p.add_argument("--wake-early-us", type=int, default=1000, help="realtime: early wake-up, µs")
    p.add_argument("--wait", choices=["block", "poll", "hybrid"], default="block")
    p.add_argument("--kind", help="a built-in kind (`asv swap KIND --bin`): refused, this is not one")
    p.add_argument("--replay", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.epoch < 1 or a.epoch > 0xFFFF_FFFF:
        p.error(f"--epoch {a.epoch}: must be 1 to 4294967295")
    return a


def _who():
    return os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else "controller"


def _die_with_parent():
    """SIGTERM when the supervisor dies (PR_SET_PDEATHSIG), as the Rust processes do."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        pass


def _apply_cpu(cpus):
    if not cpus:
        return
    try:
        wanted = {int(c) for c in cpus.split(",") if c}
        os.sched_setaffinity(0, wanted)
    except (ValueError, OSError) as e:
        raise BadInput(f"--cpu {cpus}: {e}") from None


def _apply_rt_priority(priority, log):
    if priority is None:
        return
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, PermissionError) as e:
        log(f"SCHED_FIFO {priority} not permitted ({e}); staying with the default scheduler")


def run_controller(make, argv=None):
    """A complete controller process around the law `make(scenario)` builds; returns the exit
    code (0; 2 for bad input: a `BadInput` or `ScenarioError` from `make`; 1 otherwise).

        def main():
            return asv_node.run_controller(lambda scenario: MyLaw(scenario))

        if __name__ == "__main__":
            sys.exit(main())
    """
    os.umask(0o077)
    who = _who()
    log = lambda msg: print(f"{who}: {msg}", file=sys.stderr, flush=True)  # noqa: E731
    quiet = lambda msg: None  # noqa: E731
    try:
        args = parse_args(argv, prog=who)
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else 2
    try:
        _die_with_parent()
        _apply_cpu(args.cpu)
        scenario = Scenario(args.scenario, args.duration)
        if args.kind is not None:
            raise BadInput(f"--kind {args.kind}: this controller is a law of its own, not a built-in kind")
        law = make(scenario)
        name = getattr(law, "name", None)
        if not is_valid_name(name):
            raise BadInput(
                f"controller name `{name}`: must be 1 to 32 lowercase letters, digits or `-`, starting with a letter"
            )
        if args.replay:
            serve_replay(law, sys.stdin.buffer, sys.stdout.buffer)
            return 0
        _run_instance(law, args, scenario, log if os.environ.get("ASV_PY_LOG") else quiet)
        return 0
    except BadInput as e:
        print(f"{who}: error: {e}", file=sys.stderr, flush=True)
        return 2
    except (RuntimeError, IpcError, OSError) as e:
        if _signals.requested:
            # SIGINT/SIGTERM ended a wait: a requested end, not a failure.
            return 0
        print(f"{who}: error: {e}", file=sys.stderr, flush=True)
        return 1


def _run_instance(law, args, scenario, log):
    ports = IpcPorts(args.prefix, args.epoch, law.name)
    try:
        # After the node exists: iceoryx2's own handlers would be replaced by ours anyway,
        # and ours wake the waits below (their WaitSet returns on the signal).
        def on_signal(_signum, _frame):
            _signals.requested = True

        signal.signal(signal.SIGINT, on_signal)
        signal.signal(signal.SIGTERM, on_signal)
        if not args.lockstep:
            _apply_rt_priority(args.rt_priority, log)
        opts = Options(
            epoch=args.epoch,
            activate_at=args.activate_at,
            lockstep=args.lockstep,
            no_spin=args.no_spin,
            wake_early_ns=0 if args.no_spin else args.wake_early_us * 1000,
            wait=args.wait,
            watchdog_ns=int(max(args.watchdog, 0.1) * 1e9),
            heartbeat_ns=heartbeat_ns(scenario.hang_timeout),
            dt=scenario.dt,
        )
        Instance(law, ports, Clock(), opts, log).run()
    finally:
        ports.close()
