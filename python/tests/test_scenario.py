"""The scenario keys a Python controller reads are refused as the Rust runtime refuses them:
`file: key: reason`, never a traceback."""

import os

import pytest
from conftest import CIRCULAR

from asv_node import Scenario, ScenarioError


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def with_line(old, new):
    text = open(CIRCULAR).read()
    assert old in text, old
    return text.replace(old, new, 1)


def test_the_shipped_scenario_reads_as_its_file_says():
    s = Scenario(CIRCULAR)
    assert (s.name, s.dt, s.duration) == ("circular", 0.01, 100.0)
    assert s.tau_max == (20.0, 20.0, 5.0)
    assert s.gains["kp"] == (100.0, 100.0, 1.0)
    assert (s.command_deadline, s.hang_timeout, s.bumpless_time_constant) == (0.8, 1.0, 1.0)
    assert Scenario(CIRCULAR, duration=5.0).duration == 5.0
    fl = s.external("feedback-linearization")
    assert fl["kp"] == [4.0, 4.0, 9.0]


@pytest.mark.parametrize(
    "old,new,key",
    [
        ("dt = 0.01 ", "dt = 0.0 ", "simulation.dt"),
        ("dt = 0.01 ", "dt = 5.0 ", "simulation.dt"),
        ("tau_max = [20.0, 20.0, 5.0]", "tau_max = [20.0, -1.0, 5.0]", "controller.tau_max[1]"),
        ("tau_max = [20.0, 20.0, 5.0]", "tau_max = [20.0, 5.0]", "controller.tau_max"),
        ("kp = [100.0, 100.0, 1.0]", "kp = [100.0, \"x\", 1.0]", "controller.gains.kp[1]"),
        ("ki = [0.0, 0.0, 1.0]", "ki = [0.0, 0.0, -1.0]", "controller.gains.ki[2]"),
        ("command_deadline = 0.8", "command_deadline = 1.5", "realtime.command_deadline"),
        ("hang_timeout = 1.0", "hang_timeout = 0.001", "realtime.hang_timeout"),
        ("derivative_bandwidth = 20.0", "derivative_bandwidth = nan", "controller.derivative_bandwidth"),
        ("[simulation]", "[simulation\n", "(syntax)"),
    ],
)
def test_a_bad_key_is_named(tmp_path, old, new, key):
    path = write(tmp_path, with_line(old, new))
    with pytest.raises(ScenarioError) as e:
        Scenario(path)
    assert e.value.key == key
    assert str(e.value).startswith(f"{path}: {key}: ")


def test_files_that_are_not_scenarios_are_refused_without_blocking(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(ScenarioError, match="not a regular file"):
        Scenario(str(fifo))
    big = write(tmp_path, "#" * (1 << 20) + "\n", "big.toml")
    with pytest.raises(ScenarioError, match="at most 1048576 bytes"):
        Scenario(big)
    with pytest.raises(ScenarioError, match="cannot open"):
        Scenario(str(tmp_path / "missing.toml"))
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"name = \"\xff\"\n")
    with pytest.raises(ScenarioError, match="not UTF-8"):
        Scenario(str(bad))


def test_an_external_table_is_checked_key_by_key():
    s = Scenario(CIRCULAR)
    with pytest.raises(ScenarioError, match=r"external\.lqr: missing table"):
        s.external("lqr")
    with pytest.raises(ScenarioError, match=r"external\.feedback-linearization\.ki: unknown field"):
        s.external("feedback-linearization", {"kp": ..., "kd": ...})
    t = s.external("feedback-linearization", {"kp": ..., "kd": ..., "ki": ..., "extra": 7})
    assert t["extra"] == 7
    assert s.external_vector("feedback-linearization", t, "kp", positive=True) == (4.0, 4.0, 9.0)
    with pytest.raises(ScenarioError, match=r"external\.feedback-linearization\.ki\[0\]: must be positive"):
        s.external_vector("feedback-linearization", t, "ki", positive=True)
