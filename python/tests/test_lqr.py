"""The numpy LQR example (examples/python/lqr_controller.py) hands its own state over: a
`lqr ` v1 block with its integral and offset; a restart continues the failed instance's
integral and starts at the held command; another law's block seeds nothing."""

from conftest import CIRCULAR, load_example

from asv_node import ControlInput, Handover, PidState, Predecessor, Scenario, layout_id

lqr_controller = load_example("lqr_controller")


def law():
    return lqr_controller.LqrLaw(Scenario(CIRCULAR))


def inp(k):
    # A vessel held at rest just off a fixed reference: small errors on every axis (no axis
    # saturates, so the integral grows).
    return ControlInput(
        k, 0.01, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.01, 0.005, 0.002), (0.0,) * 3, (0.0,) * 3
    )


def test_a_restart_continues_its_own_integral_and_starts_at_the_held_command():
    a = law()
    for k in range(300):
        tau = a.step(inp(k)).tau
    h = a.handover()
    assert (h.layout, h.version, len(h.data)) == (layout_id(b"lqr "), 1, 48)
    assert all(abs(x) > 0.0 for x in a.integral)
    b = law()
    b.seed(298, PidState().freeze())
    b.seed(299, h)
    b.seed(200, Handover())
    b.resume(inp(300), tau)
    assert list(b.integral) == list(a.integral), "the integral carried, to the bit"
    first = b.step(inp(300)).tau
    assert all(abs(x - y) < 1e-9 for x, y in zip(first, tau)), (first, tau)
    c = law()
    c.seed(299, PidState().freeze())
    c.resume(inp(300), tau)
    assert list(c.integral) == [0.0, 0.0, 0.0], "a foreign block seeds nothing"
    b.resume(inp(301), tau)
    assert list(b.integral) == list(a.integral), "carried again on the next resync tick"
    d = law()
    d.seed(299, h)
    d.seed(300, PidState().freeze())
    d.resume(inp(300), tau)
    assert list(d.integral) == [0.0, 0.0, 0.0], "the newest applied command was another law's"


def test_a_block_of_another_version_is_taken_over_from_its_command():
    a = law()
    for k in range(300):
        tau = a.step(inp(k)).tau
    newer = Handover(layout_id(b"lqr "), 2, a.handover().data)
    b = law()
    assert b.restore(newer) is False
    b.take_over(Predecessor("lqr", newer, tau), inp(300))
    first = b.step(inp(300)).tau
    assert all(abs(x - y) < 1e-9 for x, y in zip(first, tau)), (first, tau)


def test_a_swap_to_the_same_law_continues_it_exactly():
    a = law()
    for k in range(200):
        a.step(inp(k))
    b = law()
    b.restore(a.handover())
    for k in range(200, 260):
        assert b.step(inp(k)).tau == a.step(inp(k)).tau
    d = law()
    d.restore(Handover(layout_id(b"lqr "), 2, a.handover().data))
    assert list(d.integral) == [0.0, 0.0, 0.0], "another version is ignored"
