"""The controller runtime driven without processes: a scripted fake of the run's ports (as
`node/src/controller/tests.rs` does for the Rust runtime)."""

import math

import pytest
from conftest import CIRCULAR, load_example

from asv_node import Command, Controller, Handover, Scenario, samples
from asv_node.ports import name_of, wire_name
from asv_node.runtime import Instance, Options, handover_from_wire, handover_to_wire
from asv_node.spin import SpinGovernor, parse_run_delay, thread_run_delay_ns

pid_controller = load_example("pid_controller")

FINAL = samples.StateSample.FLAG_FINAL
SKIPPED = samples.StateSample.FLAG_SKIPPED


def state(k, epoch, flags=0, x=0.0):
    s = samples.StateSample(k=k, flags=flags, active_epoch=epoch)
    s.eta[:] = (x, 0.1 * k, 0.01 * k)
    return s


def reference(k):
    r = samples.ReferenceSample(k=k)
    # Small errors (a few cm, growing in heading): the law's commands stay unsaturated.
    r.eta_ref[:] = (0.02, 0.1 * k + 0.01, 0.0105 * k)
    return r


class Step:
    def __init__(self, state, commands=(), applied=()):
        self.state = state
        self.commands = list(commands)
        self.applied = list(applied)


class FakePorts:
    """One state per look at the state port; references all there; what the watch ports show
    is released with each state. The plant applies the active epoch's commands from tick
    `apply_from` on, and says so with the next state (as the real one does)."""

    def __init__(self, script, stop_at=None, apply_from=0):
        self.apply_from = apply_from
        self.active_epoch = None
        self.script = [s if isinstance(s, Step) else Step(s) for s in script]
        self.refs = [reference(k) for k in range(64)]
        self.refs_taken = False
        self.pending_commands = []
        self.pending_applied = []
        self._watching = True
        self.sent = []
        self.heartbeats = 0
        self.stop_at = stop_at
        self.last_k = 0
        self.spin_until = []

    def _next(self):
        if not self.script:
            raise AssertionError("the script ran out: the instance did not end")
        step = self.script.pop(0)
        self.pending_commands += step.commands
        self.pending_applied += step.applied
        self.last_k = step.state.k
        self.active_epoch = step.state.active_epoch
        return step.state

    def wait_for_start(self):
        return 1_000_000_000

    def drain_states(self):
        return [self._next()] if self.script else []

    def recv_state(self, spin_until_ns, until_ns):
        self.spin_until.append(spin_until_ns)
        return self._next()

    def drain_references(self):
        if self.refs_taken:
            return []
        self.refs_taken = True
        return list(self.refs)

    def recv_reference(self, spin_until_ns, until_ns):
        return None

    def drain_watch(self):
        c, a = self.pending_commands, self.pending_applied
        self.pending_commands, self.pending_applied = [], []
        return c, a

    def watching(self):
        return self._watching

    def stop_watching(self):
        self._watching = False

    def send_command(self, sample):
        copy = samples.CommandSample.from_buffer_copy(sample)
        self.sent.append(copy)
        if copy.epoch == self.active_epoch and copy.k >= self.apply_from:
            a = samples.AppliedSample(
                k=copy.k, epoch=copy.epoch, status=samples.AppliedSample.STATUS_APPLIED,
                source_k=copy.k, handover=copy.handover,
            )
            a.tau[:] = copy.tau
            self.pending_applied.append(a)

    def heartbeat(self):
        self.heartbeats += 1

    def stop_requested(self):
        return self.stop_at is not None and self.last_k >= self.stop_at

    def terminated(self):
        return False


class ManualClock:
    def __init__(self, run_delay_per_look=0):
        self.t = 1_000_000_000
        self.sleeps = []
        self.run_delay = 0
        self.run_delay_per_look = run_delay_per_look

    def now_ns(self):
        self.t += 1000
        return self.t

    def sleep_until_ns(self, t):
        self.sleeps.append(t)
        self.t = max(self.t, t)

    def run_delay_ns(self):
        # A host that keeps the thread off the CPU this long between any two looks.
        self.run_delay += self.run_delay_per_look
        return self.run_delay


def law():
    return pid_controller.PidLaw(Scenario(CIRCULAR))


def run(script, epoch=1, lockstep=True, stop_at=None, make=law, apply_from=0, clock=None, **kw):
    ports = FakePorts(script, stop_at, apply_from)
    clock = clock or ManualClock()
    inst = Instance(make(), ports, clock, Options(epoch=epoch, lockstep=lockstep, **kw))
    return inst.run(), ports, inst


T0 = 1_000_000_000  # the fake's START time
PERIOD = 10_000_000


@pytest.mark.parametrize(
    "wait,spin_after_t_k",
    [("block", None), ("poll", PERIOD // 2), ("hybrid", 200_000)],
)
def test_each_realtime_wait_sleeps_and_polls_as_it_says(wait, spin_after_t_k):
    script = [state(k, 1) for k in range(4)] + [state(4, 1, FINAL)]
    exit, ports, inst = run(script, lockstep=False, wait=wait, wake_early_ns=300_000)
    assert exit.why == "final"
    # Tick 0's state is taken while still watching (standby); the waits are ticks 1 to 4.
    if spin_after_t_k is None:
        # Blocks on the state's event from the end of the tick before: no sleep, no spin.
        assert inst.clock.sleeps == []
        assert ports.spin_until == [0] * 4
    else:
        # Wakes 300 µs before each t_k once active, then polls until its margin after t_k.
        assert inst.clock.sleeps == [T0 + k * PERIOD - 300_000 for k in range(1, 5)]
        assert ports.spin_until == [T0 + k * PERIOD + spin_after_t_k for k in range(1, 5)]


@pytest.mark.parametrize("wait", ["poll", "hybrid"])
def test_a_polling_wait_blocks_while_its_polls_are_preempted(wait):
    script = [state(k, 1) for k in range(40)] + [state(40, 1, FINAL)]
    clock = ManualClock(run_delay_per_look=1_000_000)
    exit, ports, inst = run(script, lockstep=False, wait=wait, clock=clock)
    assert exit.why == "final"
    assert [c.k for c in ports.sent] == list(range(40))
    # ports.spin_until[i] is the wait for state i + 1 (tick 0's comes in standby). Polled:
    # the first active tick, then one tick after each hold of 2, 4, 8, 16.
    polled = [i + 1 for i, s in enumerate(ports.spin_until) if s > 0]
    assert polled == [1, 4, 9, 18, 35]
    assert inst.spins.contended_ticks == 5
    assert len(clock.sleeps) == 5


def test_the_spin_governor_holds_longer_each_time_up_to_the_bound():
    g = SpinGovernor()
    holds = []
    for _ in range(12):
        assert g.spin()
        g.observe(True, 2_000_000)
        held = 0
        while not g.spin():
            g.observe(False, 0)
            held += 1
        holds.append(held)
    assert holds == [2, 4, 8, 16, 32, 64, 128, 256, 512, 1024, 1024, 1024]
    g.observe(True, 10_000)
    assert g.spin() and g.level == 9
    assert parse_run_delay(b"138709 2565534 2\n") == 2_565_534
    assert parse_run_delay(b"1\n") is None
    assert thread_run_delay_ns() is not None


def test_lockstep_spins_briefly_and_no_spin_never():
    _, ports, _ = run([state(0, 1), state(1, 1, FINAL)])
    assert all(0 < s for s in ports.spin_until)
    _, ports, _ = run([state(0, 1), state(1, 1, FINAL)], no_spin=True)
    assert ports.spin_until == [0]


def command_of(epoch, k, name, tau, handover):
    c = samples.CommandSample(k=k, epoch=epoch, name=wire_name(name))
    c.tau[:] = tau
    handover_to_wire(handover, c.handover)
    return c


def test_an_active_instance_commands_every_tick_and_ends_at_the_final_state():
    exit, ports, _ = run([state(k, 1) for k in range(5)] + [state(5, 1, FINAL)])
    assert exit.why == "final"
    assert [c.k for c in ports.sent] == [0, 1, 2, 3, 4]
    assert all(c.epoch == 1 and name_of(c.name) == "py-pid" for c in ports.sent)
    # The same law stepped by hand gives the same commands, bit for bit.
    ref = law()
    for c in ports.sent:
        s, r = state(c.k, 1), reference(c.k)
        tau = ref.command(tuple(r.eta_ref), tuple(s.eta))
        assert tuple(c.tau) == tuple(tau)
        assert tuple(c.gains) == ref.log_gains
        assert handover_from_wire(c.handover) == ref.handover()


def test_skipped_ticks_get_no_command():
    exit, ports, _ = run([state(0, 1), state(1, 1, SKIPPED), state(2, 1), state(3, 1, FINAL)])
    assert exit.why == "final"
    assert [c.k for c in ports.sent] == [0, 2]


def test_once_active_any_other_epoch_supersedes():
    exit, ports, _ = run([state(0, 1), state(1, 1), state(2, 2)])
    assert (exit.why, exit.tick, exit.by) == ("superseded", 2, 2)
    assert [c.k for c in ports.sent] == [0, 1]


def test_a_stop_request_ends_it_at_a_control_check():
    exit, ports, _ = run([state(k, 1) for k in range(40)], stop_at=16)
    assert exit.why == "stopped"
    assert [c.k for c in ports.sent] == list(range(16))


def rust_pid_commanded(ticks):
    """The law that epoch 1, the Rust PID, ran (here: the same law, stepped by hand), and the
    script of its ticks `0..ticks`, each state with that epoch's command."""
    old = law()
    script = []
    for k in range(ticks):
        s, r = state(k, 1), reference(k)
        tau = old.command(tuple(r.eta_ref), tuple(s.eta))
        script.append(Step(s, commands=[command_of(1, k, "pid", tau, old.handover())]))
    return old, script


def test_a_swap_continues_the_rust_pid_from_its_handover_exactly():
    # The Rust PID commanded ticks 0..=2; epoch 2 takes over at tick 3 and must give exactly
    # the command the old one would have given.
    old, script = rust_pid_commanded(3)
    script += [Step(state(3, 2)), Step(state(4, 2)), Step(state(5, 2, FINAL))]
    exit, ports, _ = run(script, epoch=2)
    assert exit.why == "final"
    assert [c.k for c in ports.sent] == [3, 4]
    for c in ports.sent:
        s, r = state(c.k, 2), reference(c.k)
        want = old.command(tuple(r.eta_ref), tuple(s.eta))
        assert tuple(c.tau) == tuple(want)


def test_a_restart_sends_the_held_command_bit_for_bit_until_the_plant_applies_one():
    # Epoch 1 (the same law) commanded ticks 0..=9 and died; the plant holds its tick-9 command.
    old = law()
    for k in range(10):
        s, r = state(k, 1), reference(k)
        held = tuple(old.command(tuple(r.eta_ref), tuple(s.eta)))
    applied = samples.AppliedSample(
        k=9, epoch=1, status=samples.AppliedSample.STATUS_APPLIED, source_k=9
    )
    applied.tau[:] = held
    script = [Step(state(10, 2), applied=[applied])] + [state(k, 2) for k in range(11, 16)]
    script.append(state(16, 2, FINAL))
    # Our tick-10 command misses its deadline: the plant applies ours from tick 11.
    exit, ports, _ = run(script, epoch=2, apply_from=11)
    assert exit.why == "final"
    assert [c.k for c in ports.sent] == list(range(10, 16))
    assert tuple(ports.sent[0].tau) == held
    assert tuple(ports.sent[1].tau) == held
    assert not ports.watching()
    # Then the law runs freely from there, and stays within the old law's reach: the
    # surviving difference is the decaying offset, not a jump.
    for k in range(10, 16):
        s, r = state(k, 1), reference(k)
        want = old.command(tuple(r.eta_ref), tuple(s.eta))
        c = ports.sent[k - 10]
        if k > 11:
            assert tuple(c.tau) != held
            for a, b in zip(c.tau, want):
                assert abs(a - b) < 0.05, (k, tuple(c.tau), want)


def test_a_newer_epoch_supersedes_a_standby_unless_its_scheduled_tick_is_ahead():
    exit, _, _ = run([state(0, 1), state(1, 3)], epoch=2)
    assert (exit.why, exit.by) == ("superseded", 3)
    # Scheduled for tick 5: a restart of the active controller (epoch 3) leaves it waiting.
    script = [state(k, 3) for k in range(5)] + [state(5, 2), state(6, 2, FINAL)]
    exit, ports, _ = run(script, epoch=2, activate_at=5)
    assert exit.why == "final"
    assert [c.k for c in ports.sent] == [5]


def test_a_realtime_standby_shadows_and_the_plant_drops_those_commands():
    old, script = rust_pid_commanded(4)
    script += [Step(state(4, 2)), Step(state(5, 2, FINAL))]
    exit, ports, _ = run(script, epoch=2, lockstep=False)
    assert exit.why == "final"
    # Shadow commands for the ticks the old epoch commanded, then the real one.
    assert [c.k for c in ports.sent] == [0, 1, 2, 3, 4]
    s, r = state(4, 2), reference(4)
    assert tuple(ports.sent[-1].tau) == tuple(old.command(tuple(r.eta_ref), tuple(s.eta)))


class Minimal(Controller):
    """A law with only the required methods: the defaults carry it."""

    name = "minimal"

    def __init__(self):
        self.resumed = None

    def step(self, input):
        return Command((1.0, 2.0, 3.0))

    def resume(self, input, tau_applied):
        self.resumed = tau_applied


def test_a_minimal_law_takes_over_from_another_by_its_last_command():
    script = [
        Step(state(0, 1)),
        Step(state(1, 2), commands=[command_of(1, 0, "pid", (4.0, 5.0, 6.0), Handover())]),
        Step(state(2, 2, FINAL)),
    ]
    exit, ports, inst = run(script, epoch=2, make=Minimal)
    assert exit.why == "final"
    assert inst.law.resumed == (4.0, 5.0, 6.0)
    assert [tuple(c.gains) for c in ports.sent] == [(0.0,) * 9]
    assert all(math.isfinite(x) for x in ports.sent[0].tau)


def test_a_bad_controller_name_is_refused_with_exit_2(capsys):
    import asv_node

    class Bad(Minimal):
        name = "Bad Name"

    rc = asv_node.run_controller(lambda s: Bad(), ["--prefix", "x", "--scenario", CIRCULAR])
    assert rc == 2
    assert "controller name `Bad Name`" in capsys.readouterr().err


def test_unknown_arguments_exit_2(capsys):
    import asv_node

    rc = asv_node.run_controller(lambda s: Minimal(), ["--prefix", "x", "--scenario", CIRCULAR, "--frobnicate"])
    assert rc == 2
    assert "--frobnicate" in capsys.readouterr().err


@pytest.mark.parametrize("k", [0, 5])
def test_ring_keeps_references_by_tick(k):
    from asv_node.runtime import _RefRing

    ring = _RefRing()
    ring.insert(reference(k))
    assert ring.get(k).k == k
    assert ring.get(k + _RefRing.RING) is None


def test_a_block_round_trips_through_the_wire_and_an_overlong_one_is_refused():
    h = Handover(7, 3, bytes(range(240)))
    w = samples.HandoverState()
    w.bytes[:] = [0xAA] * 240
    handover_to_wire(Handover(7, 3, b"\x01\x02"), w)
    assert bytes(w.bytes)[2:] == bytes(238), "zeros after the block's bytes"
    handover_to_wire(h, w)
    assert handover_from_wire(w) == h
    w.len = 241
    assert handover_from_wire(w) is None
    with pytest.raises(ValueError):
        Handover(1, 1, bytes(241))
    with pytest.raises(ValueError):
        Handover(1 << 32, 1)
    grown = Handover(7, 1, b"")
    grown.data = bytes(300)  # changed by a law after it was built
    with pytest.raises(ValueError):
        handover_to_wire(grown, w)
    assert handover_from_wire(w) is None, "w still says 241 bytes: untouched by the refusal"
