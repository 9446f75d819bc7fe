"""A channel that carries no signal is named, with the fix, not shown as 'held 100 %'."""

import numpy as np
import pytest
from click.testing import CliRunner

from test_io_helpers import make_raw
from tiltlog.cli import cli
from tiltlog.errors import UnusableChannel
from tiltlog.io import align_channels
from tiltlog.io.sanity import channel_problems, require_usable
from tiltlog.io.writers import write_channels
from tiltlog.log import RawChannel


def _raw(**const):
    raw = make_raw(seed=2, dur_s=6.0, channels=("tilt", "gyro", "encoder"))
    for name, value in const.items():
        ch = raw[name]
        raw[name] = RawChannel(name, ch.t_s, np.full_like(ch.values, value), f"column {name!r}", "deg/s")
    return raw


@pytest.mark.parametrize("name,value", [("gyro", 0.0), ("encoder", 12.5), ("tilt", 3.0)])
def test_constant_channel_is_a_problem_with_the_fix(name, value):
    log = align_channels(_raw(**{name: value}), source="x.csv")
    problems = channel_problems(log)
    assert list(problems) == [name]
    msg = problems[name]
    assert f"{name} is {value:g} " in msg and "carries no signal" in msg and f"--map {name}=" in msg
    assert "info LOG --all" in msg
    assert msg in log.warnings and log.warnings.count(msg) == 1
    with pytest.raises(UnusableChannel, match=f"x.csv: {name} is"):
        require_usable(log)
    require_usable(log, [c for c in ("tilt", "gyro", "encoder") if c != name])  # the others are fine


def test_a_moving_log_has_no_problems():
    log = align_channels(_raw())
    assert channel_problems(log) == {}
    require_usable(log)


def test_info_shows_the_problem_first_and_not_held_100(tmp_path):
    p = tmp_path / "zero.mcap"
    write_channels(p, _raw(gyro=0.0), "ros2")
    res = CliRunner().invoke(cli, ["info", str(p)])
    assert res.exit_code == 0, res.output
    lines = res.output.splitlines()
    assert lines[4] == "PROBLEM:" and "gyro is 0 deg/s in all" in lines[5]
    gyro_row = next(x for x in lines if x.startswith("gyro "))
    assert "CONST" in gyro_row and "100%" not in gyro_row
    assert res.output.count("carries no signal") == 1  # not repeated under warnings
