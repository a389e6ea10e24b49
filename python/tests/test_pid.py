"""The PID port (examples/python/pid_controller.py) has the Rust law's properties; its
agreement with the Rust law, to the bit, is checked across processes by
`supervisor/tests/python.rs`."""

import io
import math
import struct

from conftest import CIRCULAR, load_example

from asv_node import ControlInput, Handover, PidState, Predecessor, Scenario, layout_id, ssa
from asv_node.replay import HELLO_MAGIC, INPUT, REPLY, serve

pid_controller = load_example("pid_controller")


def law():
    return pid_controller.PidLaw(Scenario(CIRCULAR))


def inp(k, eta, eta_ref):
    return ControlInput(k, 0.01, eta, (0.0,) * 3, eta_ref, (0.0,) * 3, (0.0,) * 3)


def test_ssa_wraps_into_the_half_open_interval_as_rust_does():
    assert ssa(math.pi) == -math.pi
    assert ssa(-math.pi) == -math.pi
    assert ssa(3 * math.pi / 2) == -math.pi / 2
    assert abs(ssa(-3.1 - 3.1) - (2 * math.pi - 6.2)) < 1e-12


def test_the_first_tick_has_no_derivative_kick_and_saturates_per_axis():
    p = law()
    cmd = p.step(inp(0, (0.0, 0.0, 0.0), (0.05, -0.02, 0.3)))
    # kp = 100, 100, 1: 5 N, -2 N, 0.3 N m (the heading error through ssa); no derivative
    # term on the first tick.
    assert cmd.tau == [100.0 * 0.05, 100.0 * -0.02, ssa(0.3)]
    cmd = p.step(inp(1, (0.0, 0.0, 0.0), (1.0, 1.0, 3.0)))
    assert cmd.tau == [20.0, 20.0, 5.0]


def test_the_earth_frame_channels_are_rotated_into_the_body():
    p = law()
    # Heading east: a northward error is a force to port (-y body).
    cmd = p.step(inp(0, (0.0, 0.0, math.pi / 2), (0.1, 0.0, math.pi / 2)))
    assert abs(cmd.tau[0]) < 1e-12 and abs(cmd.tau[1] + 10.0) < 1e-12


def test_saturation_does_not_wind_up_the_heading_integrator():
    p = law()
    # A constant 3 rad heading error for 20 s: K_p e = 3 N m, and the integrator (K_i = 1)
    # drives the command into the 5 N m limit, where integration stops.
    for k in range(2000):
        cmd = p.step(inp(k, (0.0, 0.0, 0.0), (0.0, 0.0, 3.0)))
    assert cmd.tau[2] == 5.0
    # Without anti-windup it would hold 60 rad s; it holds what reaching the limit took.
    assert 2.0 <= PidState.thaw(p.handover()).integral[2] < 2.0 + 0.03


def test_taking_over_a_rust_pid_continues_it_exactly_and_another_law_from_its_command():
    a = law()
    for k in range(50):
        a.step(inp(k, (0.0, 0.01 * k, 0.0), (0.02, 0.01 * k + 0.03, 0.1)))
    b = law()
    nxt = inp(50, (0.0, 0.5, 0.0), (0.02, 0.53, 0.1))
    b.take_over(Predecessor("pid", a.handover().copy(), (0.0, 0.0, 0.0)), nxt)
    assert b.step(nxt).tau == a.step(nxt).tau
    c = law()
    c.take_over(Predecessor("lqr", Handover(), (1.5, -0.5, 0.25)), nxt)
    tau = c.step(nxt).tau
    assert all(abs(x - y) < 1e-12 for x, y in zip(tau, (1.5, -0.5, 0.25))), tau


def test_the_pid_block_is_the_rust_layout_and_a_foreign_one_is_ignored():
    a = law()
    for k in range(20):
        a.step(inp(k, (0.0, 0.01 * k, 0.0), (0.02, 0.01 * k + 0.03, 0.1)))
    h = a.handover()
    # layout `pid ` v1, 100 bytes: 9 doubles, a u32 flag, 3 doubles (as the Rust PidState).
    assert (h.layout, h.version, len(h.data)) == (layout_id(b"pid "), 1, 100)
    s = PidState.thaw(h)
    assert s == a.pid.state and s.has_previous
    assert struct.unpack_from("<d", h.data, 0)[0] == s.integral[0]
    b = law()
    b.restore(Handover(layout_id(b"lqr "), 1, h.data))
    b.restore(Handover(h.layout, 2, h.data))
    b.restore(Handover(h.layout, 1, h.data[:99]))
    nan = bytearray(h.data)
    nan[0:8] = struct.pack("<d", math.nan)
    b.restore(Handover(h.layout, 1, bytes(nan)))
    assert b.pid.state == PidState(), "every foreign or damaged block is ignored"
    b.restore(h)
    assert b.pid.state == a.pid.state


def test_replay_answers_every_frame_with_the_law_command():
    frames = b"".join(
        INPUT.pack(k, 0.01, 0.0, 0.0, 0.0, 0, 0, 0, 0.02, 0.01, 0.1, 0, 0, 0, 0, 0, 0)
        for k in range(3)
    )
    out = io.BytesIO()
    assert serve(law(), io.BytesIO(frames), out) == 3
    data = out.getvalue()
    assert data[:8] == HELLO_MAGIC and data[8] == 6 and data[9:15] == b"py-pid"
    replies = data[15:]
    assert len(replies) == 3 * REPLY.size
    ref = law()
    for k in range(3):
        got = REPLY.unpack_from(replies, k * REPLY.size)
        want = ref.step(inp(k, (0.0, 0.0, 0.0), (0.02, 0.01, 0.1)))
        assert list(got[:3]) == want.tau and got[3:] == want.gains
    assert struct.calcsize("<Q16d") == 136
