"""A channel that carries no signal is named, with the fix, not shown as 'held 100 %'."""

import numpy as np
import pytest
from click.testing import CliRunner

from test_io_helpers import make_raw
from tiltlog.cli import cli
from tiltlog.errors import LogFormatError, UnusableChannel
from tiltlog.io import align_channels
from tiltlog.io.sanity import channel_problems, require_usable
from tiltlog.io.writers import write_channels
from tiltlog.log import RawChannel


def _raw(dur_s=6.0, **const):
    raw = make_raw(seed=2, dur_s=dur_s, channels=("tilt", "gyro", "encoder"))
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


def test_an_optional_channel_without_signal_is_left_out_with_its_warning():
    log = align_channels(_raw(encoder=4.0), source="x.csv")
    with pytest.raises(UnusableChannel, match="x.csv: encoder is 4 deg"):
        require_usable(log)  # needed (tune, check): refused
    kept = require_usable(log, ("tilt", "gyro"), optional=("encoder",))  # fuse, identify, report: left out
    assert kept.encoder_deg is None and not kept.has_encoder and "encoder" not in kept.channels
    assert not [g for g in kept.gaps if g.channel == "encoder"]
    said = [w for w in kept.warnings if "encoder is 4 deg" in w]
    assert len(said) == 1 and said[0].endswith("encoder left out of this run (nothing is measured against it)")
    np.testing.assert_array_equal(kept.gyro_dps, log.gyro_dps)
    assert log.encoder_deg is not None  # the input Log is not changed
    assert require_usable(align_channels(_raw()), ("tilt", "gyro"), optional=("encoder",)).has_encoder


def _with(name, index, value):
    raw = make_raw(seed=3, dur_s=6.0, channels=("tilt", "gyro", "encoder"))
    ch = raw[name]
    v = ch.values.copy()
    v[index] = value
    raw[name] = RawChannel(name, ch.t_s, v, ch.source, ch.unit)
    return raw


@pytest.mark.parametrize("name,value", [("gyro", 1e308), ("gyro", -2e6), ("tilt", 1e300), ("encoder", 5e9)])
def test_absurd_samples_are_dropped_with_a_warning(name, value, recwarn):
    idx = np.array([10, 200, 401])
    raw = _with(name, idx, value)
    log = align_channels(raw)
    msg = [w for w in log.warnings if "in magnitude" in w]
    assert len(msg) == 1 and msg[0].startswith(f"{name}: 3 of {raw[name].values.size} samples beyond")
    assert "dropped" in msg[0] and f"--unit {name}=" in msg[0]
    assert log.channels[name].n_samples == raw[name].values.size - 3
    v = getattr(log, "gyro_dps" if name == "gyro" else f"{name}_deg")
    assert np.all(np.abs(v) < 1e4)
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


def test_large_but_possible_values_are_kept():
    raw = _with("gyro", np.array([50]), 9.9e5)  # below the 1e6 deg/s limit: a (wrong-unit?) spike, not corrupt
    log = align_channels(raw)
    assert not [w for w in log.warnings if "in magnitude" in w]
    assert log.channels["gyro"].n_samples == raw["gyro"].values.size


def test_an_all_absurd_channel_is_an_error():
    raw = _with("gyro", slice(None), 1e308)
    with pytest.raises(LogFormatError, match=r"channel gyro: all \d+ samples beyond 1e\+06 deg/s in magnitude"):
        align_channels(raw)


def test_python_api_makes_the_commands_check():
    """``tiltlog.fuse`` / ``analyse`` / ``identify`` / ``tune`` refuse what the commands refuse (not a silent answer)."""
    import tiltlog

    dead_gyro = align_channels(_raw(gyro=0.0), source="x.csv")
    for call in (lambda: tiltlog.fuse(dead_gyro, "paper"), lambda: tiltlog.analyse(dead_gyro),
                 lambda: tiltlog.identify(dead_gyro), lambda: tiltlog.tune(dead_gyro, methods=["cf"])):
        with pytest.raises(UnusableChannel, match="x.csv: gyro is 0 "):
            call()
    dead_encoder = align_channels(_raw(dur_s=15.0, encoder=12.5), source="x.csv")
    fused = tiltlog.fuse(dead_encoder, "cf")  # the encoder is optional here: left out, not measured against
    assert fused.to_frame().shape[0] == dead_encoder.t_s.size and fused.to_dict()["rms_deg"] is None
    with pytest.raises(UnusableChannel, match="x.csv: encoder is 12.5 "):
        tiltlog.tune(dead_encoder, methods=["cf"])
