#!/usr/bin/env python3
"""Every payload's ctypes layout is the Rust one: size, alignment, every field's offset and
the iceoryx2 type name (the constants are measured in Rust; ctypes computes its own).

Runs under pytest, or alone: `python3 python/tests/test_layout.py`.
"""

import ctypes
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from asv_node import samples  # noqa: E402


def test_every_payload_has_the_rust_layout():
    assert len(samples.PAYLOADS) == 11
    for t in samples.PAYLOADS:
        assert ctypes.sizeof(t) == t.SIZE, (t.__name__, ctypes.sizeof(t), t.SIZE)
        assert ctypes.alignment(t) == t.ALIGN, (t.__name__, ctypes.alignment(t), t.ALIGN)
        names = [f[0] for f in t._fields_]
        assert names == list(t.OFFSETS), (t.__name__, names)
        for name, offset in t.OFFSETS.items():
            assert getattr(t, name).offset == offset, (t.__name__, name)
        assert t.TYPE_NAME == "asv::" + t.__name__


def test_a_sample_round_trips_through_bytes():
    s = samples.StateSample(k=7, flags=1, active_epoch=3)
    s.eta[2] = 1.5
    b = bytes(s)
    assert len(b) == samples.StateSample.SIZE
    back = samples.StateSample.from_buffer_copy(b)
    assert (back.k, back.eta[2], back.flags, back.active_epoch) == (7, 1.5, 1, 3)
    # k is the first 8 bytes, little-endian, as in Rust.
    assert b[:8] == (7).to_bytes(8, "little")


if __name__ == "__main__":
    test_every_payload_has_the_rust_layout()
    test_a_sample_round_trips_through_bytes()
    print("python layout: ok")
