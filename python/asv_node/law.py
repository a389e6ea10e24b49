"""What a control law is, in Python: the `asv_controller::Controller` trait as a base class.

A law is pure: state and reference in, command out, once per tick; no I/O, no clock, no
logging per tick. Vectors are per axis x, y (earth frame), psi, as tuples or lists of floats.
"""

import math
import re
import struct

#: Longest controller name, bytes (it travels in every command sample).
MAX_NAME_LEN = 32

_NAME = re.compile(r"[a-z][a-z0-9-]{0,31}")


def is_valid_name(name):
    """1 to 32 bytes of `a-z`, `0-9`, `-`, starting with a letter: what `log.csv`'s
    `controller` column takes (as `asv_controller::is_valid_name`)."""
    return isinstance(name, str) and _NAME.fullmatch(name) is not None


def ssa(a):
    """Smallest signed angle: `a` (rad) wrapped into [-pi, pi), with the arithmetic of the
    Rust `(a + PI).rem_euclid(TAU) - PI`, so that both give the same bits."""
    r = math.fmod(a + math.pi, math.tau)
    if r < 0.0:
        r += math.tau
    return r - math.pi


def tracking_error(eta_ref, eta):
    """`e = eta_ref - eta` with the heading error wrapped by `ssa`."""
    return (eta_ref[0] - eta[0], eta_ref[1] - eta[1], ssa(eta_ref[2] - eta[2]))


class ControlInput:
    """What a law knows at tick `k`: `state_k` and `ref_k`.

    - `k`: tick; `dt`: sampling time, s
    - `eta`: pose [x, y, psi] (m, m, rad; earth frame); `nu`: [u, v, r] (m/s, m/s, rad/s)
    - `eta_ref`, `eta_ref_dot`, `eta_ref_ddot`: the reference pose and its derivatives
    """

    __slots__ = ("k", "dt", "eta", "nu", "eta_ref", "eta_ref_dot", "eta_ref_ddot")

    def __init__(self, k, dt, eta, nu, eta_ref, eta_ref_dot, eta_ref_ddot):
        self.k = k
        self.dt = dt
        self.eta = eta
        self.nu = nu
        self.eta_ref = eta_ref
        self.eta_ref_dot = eta_ref_dot
        self.eta_ref_ddot = eta_ref_ddot

    def __repr__(self):
        return f"ControlInput(k={self.k}, eta={tuple(self.eta)}, eta_ref={tuple(self.eta_ref)})"


class Command:
    """One tick's output.

    - `tau`: body-frame command [X, Y, N] (N, N, N m), saturated by the law at the scenario's
      `controller.tau_max` (the plant rejects anything beyond)
    - `gains`: the nine gains to log, `kp, ki, kd` per axis x, y, psi (zeros if the law has none)
    """

    __slots__ = ("tau", "gains")

    def __init__(self, tau, gains=(0.0,) * 9):
        self.tau = tau
        self.gains = gains


#: Bytes a hand-over block holds at most (`asv_controller::HANDOVER_CAPACITY`).
HANDOVER_CAPACITY = 240


def layout_id(tag):
    """A layout id from four ASCII bytes, e.g. `layout_id(b"lqr ")` (as the Rust `layout_id`)."""
    if not isinstance(tag, bytes) or len(tag) != 4:
        raise ValueError("a layout tag is 4 bytes")
    return int.from_bytes(tag, "little")


class Handover:
    """The state a law publishes with every command so that a successor of the same law (a
    swap) or its own restarted instance continues it: up to `HANDOVER_CAPACITY` bytes whose
    layout the law defines, tagged with the layout's id and version (the Rust
    `asv_controller::Handover`). `Handover()` is the empty block of a law without state.

    `Handover.pack(layout, version, fmt, *values)` and `h.unpack(layout, version, fmt)` write
    and read one with `struct` (little-endian formats, `"<..."`); `unpack` gives `None` for a
    block of another layout or version, of another length, or with a non-finite float."""

    __slots__ = ("layout", "version", "data")

    def __init__(self, layout=0, version=0, data=b""):
        self.layout = int(layout)
        self.version = int(version)
        self.data = bytes(data)
        self.check()

    def check(self):
        """Raises `ValueError` unless the block fits the wire: at most `HANDOVER_CAPACITY`
        bytes, a layout and a version of 32 bits."""
        if len(self.data) > HANDOVER_CAPACITY:
            raise ValueError(f"a hand-over block holds at most {HANDOVER_CAPACITY} bytes")
        for what in ("layout", "version"):
            if not 0 <= getattr(self, what) < 1 << 32:
                raise ValueError(f"a hand-over block's {what} is a 32-bit unsigned number")

    @classmethod
    def pack(cls, layout, version, fmt, *values):
        return cls(layout, version, struct.pack(fmt, *values))

    def unpack(self, layout, version, fmt):
        if (self.layout, self.version) != (layout, version):
            return None
        if len(self.data) != struct.calcsize(fmt):
            return None
        values = struct.unpack(fmt, self.data)
        if any(isinstance(v, float) and not math.isfinite(v) for v in values):
            return None
        return values

    def copy(self):
        return Handover(self.layout, self.version, self.data)

    def __eq__(self, other):
        return isinstance(other, Handover) and all(
            getattr(self, f) == getattr(other, f) for f in self.__slots__
        )

    def __repr__(self):
        return f"Handover(layout={self.layout:#010x}, version={self.version}, data={self.data!r})"


class PidState:
    """The paper PID's hand-over state, as the Rust `PidState`: integrators, filtered error
    rate, previous error and a decaying offset, per axis; layout `pid ` v1 (9 doubles, a u32
    flag, 3 doubles), so a Python law of the same name continues the Rust PID exactly."""

    __slots__ = ("integral", "derivative", "previous_error", "has_previous", "bias")

    LAYOUT = layout_id(b"pid ")
    VERSION = 1
    FORMAT = "<9dI3d"

    def __init__(
        self,
        integral=(0.0, 0.0, 0.0),
        derivative=(0.0, 0.0, 0.0),
        previous_error=(0.0, 0.0, 0.0),
        has_previous=False,
        bias=(0.0, 0.0, 0.0),
    ):
        self.integral = list(integral)
        self.derivative = list(derivative)
        self.previous_error = list(previous_error)
        self.has_previous = bool(has_previous)
        self.bias = list(bias)

    def freeze(self):
        """This state as a `Handover` block."""
        return Handover.pack(
            self.LAYOUT,
            self.VERSION,
            self.FORMAT,
            *self.integral,
            *self.derivative,
            *self.previous_error,
            1 if self.has_previous else 0,
            *self.bias,
        )

    @classmethod
    def thaw(cls, handover):
        """The state in `handover`, or `None` when it is not a valid `pid ` v1 block."""
        v = handover.unpack(cls.LAYOUT, cls.VERSION, cls.FORMAT)
        if v is None or v[9] not in (0, 1):
            return None
        return cls(v[0:3], v[3:6], v[6:9], v[9] == 1, v[10:13])

    def copy(self):
        return PidState(
            self.integral, self.derivative, self.previous_error, self.has_previous, self.bias
        )

    def __eq__(self, other):
        return isinstance(other, PidState) and all(
            getattr(self, f) == getattr(other, f) for f in self.__slots__
        )

    def __repr__(self):
        return "PidState(" + ", ".join(f"{f}={getattr(self, f)!r}" for f in self.__slots__) + ")"


class Predecessor:
    """The instance a law takes over from at a swap: what it published with its command of
    the tick before (`name`, `handover`, and `tau`, N, N, N m)."""

    __slots__ = ("name", "handover", "tau")

    def __init__(self, name, handover, tau):
        self.name = name
        self.handover = handover
        self.tau = tau


class Controller:
    """Subclass it: `name`, `step`, `handover`, `restore` and `resume` are the law; the others
    have defaults. `asv_node.run_controller` calls them, never the law itself."""

    #: The `controller` column of the log (see `is_valid_name`).
    name = "controller"

    def step(self, input):
        """One tick: a `Command` for the `ControlInput`."""
        raise NotImplementedError

    def handover(self):
        """The hand-over state after the last step (export): a `Handover` block of the
        law's own layout, or the empty one."""
        return Handover()

    def restore(self, handover):
        """Continues from a hand-over state of the same law (import). Return `False` for a
        block of another layout or version (`Handover.unpack` gives `None`), leaving the
        state as it was: `take_over` then starts from the predecessor's last command.
        Returning nothing counts as restored."""
        return False

    def take_over(self, previous, input):
        """Takes over the loop from `previous` (a `Predecessor`) at the first tick this
        instance commands. Default: continue the same law's state when the name is this
        law's and its block restores, else start from its last command as `resume` does."""
        if not (previous.name == self.name and self.restore(previous.handover) is not False):
            self.resume(input, previous.tau)

    def seed(self, k, handover):
        """Follows the hand-over state of tick `k`'s accepted command while this instance
        waits to take over after a failure. Default: ignored."""

    def observe(self, input):
        """Follows a tick of a loop this instance does not command yet. Default: ignored."""

    def resume(self, input, tau_applied):
        """Starts commanding a loop whose previous instance failed: the next `step(input)`
        must return `tau_applied` (the command the plant holds), and continue smoothly."""
        raise NotImplementedError
