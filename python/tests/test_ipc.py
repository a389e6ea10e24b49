#!/usr/bin/env python3
"""The private-root check of `asv_node.ipc` refuses a symlink, also given with the trailing
`/` the root has (which makes lstat follow it).

Runs under pytest, or alone: `python3 python/tests/test_ipc.py`.
"""

import os
import sys
import tempfile

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from asv_node import ipc  # noqa: E402


def test_a_symlink_is_refused_with_or_without_a_trailing_slash():
    with tempfile.TemporaryDirectory() as base:
        target = os.path.join(base, "target")
        os.mkdir(target, 0o700)
        os.chmod(target, 0o700)
        ipc._check_private_dir(target + "/")
        link = os.path.join(base, "link")
        os.symlink(target, link)
        for given in (link, link + "/", link + "//"):
            try:
                ipc._check_private_dir(given)
            except ipc.IpcError as e:
                assert str(e) == f"{given}: not a directory", e
            else:
                raise AssertionError(f"{given}: a symlink was accepted")


if __name__ == "__main__":
    test_a_symlink_is_refused_with_or_without_a_trailing_slash()
    print("ok")
