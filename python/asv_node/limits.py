# Generated from the Rust scenario rules by `asv_node::scenario::python::module`; do not edit.
"""The limits, defaults and key names of a scenario file, as `asv_node::scenario` has them."""

#: A scenario file may have at most this many bytes.
MAX_FILE_BYTES = 1048576
#: The sampling time's limits, s.
MIN_DT = 0.0001
MAX_DT = 1.0
#: Longest `realtime.hang_timeout`, s.
HANG_TIMEOUT_LIMIT = 60.0
#: Defaults of the keys a file may leave out.
DEFAULT_COMMAND_DEADLINE = 0.8
DEFAULT_HANG_TIMEOUT = 1.0
DEFAULT_BUMPLESS_TIME_CONSTANT = 1.0
#: The `[vessel]` table's numbers, and those of its `added_mass` and `damping` tables.
VESSEL_KEYS = ("iz", "m", "xg",)
ADDED_MASS_KEYS = ("n_rdot", "n_vdot", "x_udot", "y_rdot", "y_vdot",)
DAMPING_KEYS = ("n_r", "n_rr", "n_rv", "n_v", "n_vr", "n_vv", "x_u", "x_uu", "y_r", "y_rr", "y_rv", "y_v", "y_vr", "y_vv",)
