"""Shared helpers: the package from this checkout, the examples by path, a scenario file."""

import importlib.util
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.abspath(os.path.join(HERE, "..", ".."))
sys.path.insert(0, os.path.join(REPO, "python"))

CIRCULAR = os.path.join(REPO, "config", "circular.toml")


def load_example(name):
    """`examples/python/<name>.py` as a module (they are scripts, not a package)."""
    path = os.path.join(REPO, "examples", "python", f"{name}.py")
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
