"""One log through every input path (CSV, MCAP-JSON, MCAP-ROS 2) gives the same Log."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from test_io_helpers import make_raw
from tiltlog.io import load_log, read_channels
from tiltlog.io.writers import write_channels

FORMATS = [("csv", "log.csv"), ("mcap", "log.mcap"), ("ros2", "log_ros2.mcap")]


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("paths")
    raw = make_raw(seed=3, dur_s=5.0)
    out = {}
    for fmt, name in FORMATS:
        write_channels(d / name, raw, fmt)
        out[fmt] = load_log(d / name)
    return raw, out


def test_every_path_gives_the_same_log(logs):
    _, out = logs
    ref = out["csv"]
    assert ref.sample_rate_hz == 500.0
    for fmt in ("mcap", "ros2"):
        log = out[fmt]
        assert log.n_samples == ref.n_samples
        assert log.sample_rate_hz == ref.sample_rate_hz
        for name in ("t_s", "tilt_deg", "gyro_dps", "encoder_deg", "truth_deg"):
            assert_allclose(getattr(log, name), getattr(ref, name), rtol=1e-12, atol=1e-12, err_msg=f"{fmt} {name}")
        assert np.array_equal(log.tilt_new, ref.tilt_new)
        for c, info in ref.channels.items():
            assert log.channels[c].rate_hz == info.rate_hz
            assert log.channels[c].n_samples == info.n_samples
            assert log.channels[c].update_rate_hz == pytest.approx(info.update_rate_hz, rel=1e-12)
        assert log.warnings == ()


def test_sources_units_and_time_sources(logs):
    _, out = logs
    assert out["csv"].channels["gyro"].source == "column 'gyro_dps'"
    assert str(out["csv"].time_source) == "column 'time_s' (s)"
    assert out["mcap"].channels["tilt"].source == "/tilt.value"
    assert out["mcap"].time_source.kind == "header"
    ros = out["ros2"]
    assert ros.channels["gyro"].source == "/imu/data.angular_velocity.y"
    assert ros.channels["gyro"].unit == "rad/s"
    assert ros.channels["encoder"].source == "/joint_states.position[0]"
    assert ros.channels["encoder"].unit == "rad"
    assert ros.channels["tilt"].source == "/tilt/pitch_deg.data"
    assert ros.channels["tilt"].unit == "deg"
    assert dict(ros.time_source.by_kind) == {"header": ("gyro", "encoder"), "log": ("tilt", "truth")}
    assert "header (gyro, encoder)" in str(ros.time_source) and "log (tilt, truth)" in str(ros.time_source)


def test_multirate_log_is_on_the_gyro_grid(logs):
    raw, out = logs
    log = out["mcap"]
    assert {c: i.rate_hz for c, i in log.channels.items()} == {"tilt": 75.0, "gyro": 500.0, "encoder": 1000.0,
                                                               "truth": 1000.0}
    new = np.flatnonzero(log.tilt_new)
    assert np.mean(np.diff(new)) == pytest.approx(500 / 75, rel=0.01)
    # zero-order hold: the grid holds the latest tilt sample at or before each grid time
    t_tilt = raw["tilt"].t_s
    i = np.searchsorted(t_tilt, log.t_s + 1e-9, side="right") - 1
    assert_allclose(log.tilt_deg, raw["tilt"].values[i], rtol=0, atol=0)
    # linear interpolation of the gyro onto its own grid is the gyro itself
    assert_allclose(log.gyro_dps, raw["gyro"].values[: log.n_samples], rtol=1e-12)
    assert log.duration_s == pytest.approx(374 / 75, abs=0.002)  # the span where all channels overlap


def test_explicit_map_equals_discovery(tmp_path):
    raw = make_raw(seed=4, dur_s=3.0, channels=("tilt", "gyro", "encoder"))
    p = tmp_path / "r.mcap"
    write_channels(p, raw, "ros2")
    from tiltlog.io.spec import parse_spec
    spec = parse_spec(["gyro=/imu/data.angular_velocity.y", "encoder=/joint_states.position[0]",
                       "tilt=/tilt/pitch_deg.data"])
    a, _, _ = read_channels(p)
    b, _, _ = read_channels(p, spec)
    for c in a:
        assert_allclose(a[c].values, b[c].values, rtol=0)
    # the deg -> rad -> deg round trip is the only difference from the written values
    assert_allclose(a["gyro"].values, raw["gyro"].values, rtol=1e-13)
    assert_allclose(a["encoder"].t_s, raw["encoder"].t_s, rtol=0)


def test_jittered_timestamps(tmp_path):
    raw = make_raw(seed=5, dur_s=4.0, jitter_ns=100_000)  # +-100 us on a 2 ms gyro step
    p = tmp_path / "j.csv"
    write_channels(p, raw, "csv")
    log = load_log(p)
    g = log.channels["gyro"]
    assert g.rate_hz == pytest.approx(500.0, rel=0.01)
    assert 2e-5 < g.jitter_s < 2e-4
    assert log.channels["encoder"].jitter_s > 0
    assert log.n_samples == pytest.approx(299 / 75 * g.rate_hz, abs=3)
    assert log.tilt_new.sum() == pytest.approx(4.0 * 75, abs=3)
