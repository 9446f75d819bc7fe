"""--map / --unit parsing, unit conversion and column discovery."""

import numpy as np
import pytest

from tiltlog.errors import ChannelNotFound, UnitError
from tiltlog.io.spec import ChannelSpec, discover_columns, parse_spec, parse_unit, to_internal


def test_parse_spec():
    spec = parse_spec(["gyro=/imu/data.angular_velocity.y", "Time = stamp"], ["gyro=-rad/s", "time=µs"])
    assert spec.maps == {"gyro": "/imu/data.angular_velocity.y", "time": "stamp"}
    assert spec.units == {"gyro": "-rad/s", "time": "us"}


@pytest.mark.parametrize("maps,units,msg", [
    (["gyro"], [], "expected CHANNEL=VALUE"),
    (["speed=col"], [], "unknown channel 'speed'; channels are time, tilt, gyro, encoder, truth"),
    (["gyro="], [], "empty value"),
    ([], ["gyro=furlong"], "unknown unit 'furlong'"),
    ([], ["gyro=deg"], "unit 'deg' does not fit channel 'gyro'; use one of deg/s, rad/s"),
    ([], ["time=-ms"], "time cannot have its sign flipped"),
    (["gyro=a", "gyro=b"], [], "given twice"),
])
def test_bad_specs(maps, units, msg):
    with pytest.raises(UnitError, match=msg):
        parse_spec(maps, units)


def test_conversions():
    assert parse_unit("-rad/s", "gyro") == ("-rad/s", -180 / np.pi)
    x = np.array([1.0, -2.5])
    np.testing.assert_allclose(to_internal(np.deg2rad(x), "rad"), x, rtol=1e-15)
    np.testing.assert_array_equal(to_internal(x, "-deg"), -x)
    np.testing.assert_array_equal(to_internal(np.array([1500.0]), "ms"), [1.5])


def test_discovery_with_suffixes():
    names = ["Time_ms", "tilt", "GYRO_dps", "enc_deg", "truth", "temp"]
    found = discover_columns(names, ChannelSpec())
    assert found == {"time": ("Time_ms", "ms"), "tilt": ("tilt", "deg"), "gyro": ("GYRO_dps", "deg/s"),
                     "encoder": ("enc_deg", "deg"), "truth": ("truth", "deg")}
    assert discover_columns(["t", "tilt_rad", "gyro_rads"], ChannelSpec())["gyro"] == ("gyro_rads", "rad/s")
    assert discover_columns(["t", "tilt", "gyro"], ChannelSpec())["time"] == ("t", "")  # unit left to inference


def test_discovery_ambiguity_and_unknown_map():
    with pytest.raises(ChannelNotFound, match=r"ambiguous gyro channel: columns 'gyro_dps', 'gyro_rad_s'"):
        discover_columns(["t", "tilt", "gyro_dps", "gyro_rad_s"], ChannelSpec())
    spec = parse_spec(["gyro=gyro_dps"])
    assert discover_columns(["t", "tilt", "gyro_dps", "gyro_rad_s"], spec)["gyro"] == ("gyro_dps", "deg/s")
    with pytest.raises(ChannelNotFound, match=r"--map gyro=rate: no such column; columns are 't', 'tilt'"):
        discover_columns(["t", "tilt"], parse_spec(["gyro=rate"]))
