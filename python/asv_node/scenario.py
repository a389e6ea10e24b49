"""The run's scenario file, as a Python controller reads it.

The supervisor has validated the whole file before it starts a controller; a controller
started by `asv swap --scenario FILE` reads a file nobody has checked yet. So every key read
here is checked as `asv_node::Scenario` checks it, and a bad one is refused as
`file: key: reason` (the process exits 2). The vessel model, the reference and the Fuzzy-PID's
tables are the Rust processes' business and are not read.
"""

import math
import os
import stat
import tomllib

from . import limits
# The limits, defaults and key names come from the Rust definitions (`limits.py` is generated
# by `asv_node::scenario::python::module`, and a Rust test fails when it differs).
from .limits import HANG_TIMEOUT_LIMIT, MAX_DT, MAX_FILE_BYTES, MIN_DT


class BadInput(Exception):
    """Input the user must fix: the process exits 2 with this message."""


class ScenarioError(BadInput):
    """A refused key: `file: key: reason`."""

    def __init__(self, file, key, reason):
        super().__init__(f"{file}: {key}: {reason}")
        self.file = file
        self.key = key
        self.reason = reason


def _read_limited(path):
    """The file's text: a regular file (opened without blocking, so a FIFO cannot hang us)
    of at most MAX_FILE_BYTES, in UTF-8."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as e:
        raise ScenarioError(path, "(file)", f"cannot open: {e.strerror}") from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise ScenarioError(path, "(file)", "is not a regular file")
        data = f.read(MAX_FILE_BYTES + 1)
    if len(data) > MAX_FILE_BYTES:
        raise ScenarioError(
            path, "(file)", f"a scenario file may have at most {MAX_FILE_BYTES} bytes (1 MiB)"
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ScenarioError(path, "(file)", f"is not UTF-8 ({e.reason} at byte {e.start})") from None


class Scenario:
    """What a controller needs of the run's scenario.

    - `dt`: sampling time, s; `duration`: run length, s
    - `tau_max`: actuator limits (N, N, N m); `derivative_bandwidth`, rad/s;
      `bumpless_time_constant`, s
    - `gains`: the nominal PID gains, a dict of `kp`, `ki`, `kd`, each per axis
    - `command_deadline`: the plant's deadline as a fraction of the tick; `hang_timeout`, s
    - `external(name)`: your own table `[external.<name>]`
    """

    def __init__(self, path, duration=None):
        self.source = path
        text = _read_limited(path)
        try:
            self._table = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise ScenarioError(path, "(syntax)", f"TOML syntax error: {e}") from None
        t = self._table
        self.name = self._get(t, "name", str)
        self.dt = self._number("simulation.dt")
        if not (self.dt > 0 and MIN_DT <= self.dt <= MAX_DT):
            self._bad("simulation.dt", f"must be between {MIN_DT:g} s and {MAX_DT:g} s, got {self.dt}")
        self.duration = self._number("simulation.duration")
        if duration is not None:
            if not (math.isfinite(duration) and duration > 0):
                raise BadInput(f"--duration: must be a positive number of seconds, got {duration}")
            self.duration = duration
        if not self.duration >= self.dt:
            self._bad("simulation.duration", f"must be at least one tick (dt = {self.dt})")
        self.tau_max = self._vector("controller.tau_max", positive=True)
        self.derivative_bandwidth = self._number("controller.derivative_bandwidth")
        if not self.derivative_bandwidth > 0:
            self._bad("controller.derivative_bandwidth", f"must be positive, got {self.derivative_bandwidth}")
        self.bumpless_time_constant = self._number("controller.bumpless_time_constant", limits.DEFAULT_BUMPLESS_TIME_CONSTANT)
        if not self.bumpless_time_constant > 0:
            self._bad(
                "controller.bumpless_time_constant",
                f"must be positive, got {self.bumpless_time_constant}",
            )
        self.gains = {
            g: self._vector(f"controller.gains.{g}", positive=False) for g in ("kp", "ki", "kd")
        }
        self.command_deadline = self._number("realtime.command_deadline", limits.DEFAULT_COMMAND_DEADLINE)
        if not 0.0 < self.command_deadline < 1.0:
            self._bad(
                "realtime.command_deadline",
                f"must be a fraction of the tick strictly between 0 and 1, got {self.command_deadline}",
            )
        self.hang_timeout = self._number("realtime.hang_timeout", limits.DEFAULT_HANG_TIMEOUT)
        min_hang = 2.0 * self.dt
        if not min_hang <= self.hang_timeout <= HANG_TIMEOUT_LIMIT:
            self._bad(
                "realtime.hang_timeout",
                f"must be between two ticks ({min_hang} s) and {HANG_TIMEOUT_LIMIT} s, got {self.hang_timeout}",
            )

    def _bad(self, key, reason):
        raise ScenarioError(self.source, key, reason)

    def _lookup(self, dotted):
        node = self._table
        for part in dotted.split("."):
            if not isinstance(node, dict) or part not in node:
                return None
            node = node[part]
        return node

    def _get(self, table, key, kind):
        v = table.get(key)
        if not isinstance(v, kind):
            self._bad(key, f"missing or not a {kind.__name__}")
        return v

    def _number(self, key, default=None):
        v = self._lookup(key)
        if v is None:
            if default is None:
                self._bad(key, "missing")
            return default
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self._bad(key, f"must be a number, got {v!r}")
        if not math.isfinite(v):
            self._bad(key, f"must be a finite number, got {v}")
        return float(v)

    def _vector(self, key, positive):
        return self._vector_value(key, self._lookup(key), positive)

    def _vector_value(self, key, v, positive):
        if not isinstance(v, list) or len(v) != 3:
            self._bad(key, "must be an array of 3 numbers (x, y, psi)")
        out = []
        for i, x in enumerate(v):
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                self._bad(f"{key}[{i}]", f"must be a finite number, got {x!r}")
            if positive and not x > 0:
                self._bad(f"{key}[{i}]", f"must be positive, got {x}")
            if not positive and x < 0:
                self._bad(f"{key}[{i}]", f"must not be negative, got {x}")
            out.append(float(x))
        return tuple(out)

    #: The `[vessel]` keys (Fossen's parameters, docs/model.md), each a finite number.
    VESSEL_KEYS = limits.VESSEL_KEYS
    ADDED_MASS_KEYS = limits.ADDED_MASS_KEYS
    DAMPING_KEYS = limits.DAMPING_KEYS

    def vessel(self):
        """The `[vessel]` table as a dict of floats, `added_mass` and `damping` as dicts
        (signs as in the file: the hydrodynamic derivatives are negative)."""
        out = {k: self._number(f"vessel.{k}") for k in self.VESSEL_KEYS}
        for k in ("m", "iz"):
            if not out[k] > 0:
                self._bad(f"vessel.{k}", f"must be positive, got {out[k]}")
        out["added_mass"] = {k: self._number(f"vessel.added_mass.{k}") for k in self.ADDED_MASS_KEYS}
        out["damping"] = {k: self._number(f"vessel.damping.{k}") for k in self.DAMPING_KEYS}
        return out

    def external_names(self):
        """The names of the `[external.<name>]` tables the file has."""
        t = self._lookup("external")
        return sorted(t) if isinstance(t, dict) else []

    def external(self, name, keys=None):
        """Your table `[external.<name>]` as a dict. With `keys` (a dict of key -> default,
        `...` for required), unknown keys and missing required ones are refused as
        `file: external.<name>.<key>: reason`, and defaults are filled in."""
        table_key = f"external.{name}"
        table = self._lookup(table_key)
        if not isinstance(table, dict):
            self._bad(table_key, f"missing table; the {name} controller reads its settings from it")
        if keys is None:
            return dict(table)
        for k in table:
            if k not in keys:
                expected = ", ".join(f"`{x}`" for x in keys)
                self._bad(f"{table_key}.{k}", f"unknown field `{k}`, expected one of {expected}")
        out = {}
        for k, default in keys.items():
            if k in table:
                out[k] = table[k]
            elif default is ...:
                self._bad(table_key, f"missing field `{k}`")
            else:
                out[k] = default
        return out

    def external_vector(self, name, table, key, positive=False):
        """`table[key]` of `external(name)` as 3 finite floats (not negative; with
        `positive`, above zero), refused as `file: external.<name>.<key>: reason`."""
        return self._vector_value(f"external.{name}.{key}", table.get(key), positive)

    def external_number(self, name, table, key, positive=False):
        """`table[key]` of `external(name)` as a finite float, refused in words otherwise."""
        full = f"external.{name}.{key}"
        v = table.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            self._bad(full, f"must be a finite number, got {v!r}")
        if positive and not v > 0:
            self._bad(full, f"must be positive, got {v}")
        return float(v)
