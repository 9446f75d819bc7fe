"""The clock's origin changes nothing: a log read from 0 and the same log at 2023 wall-clock time.

Every source and unit: CSV time in s / ms / us (decimal text) and ns (integers), MCAP log,
publish and header time (JSON), ROS 2 CDR header stamps. The Logs must be equal to 1e-9
relative, and so must what ``identify`` finds.
"""

import json

import numpy as np
import pytest
from mcap.writer import Writer
from mcap_ros2.writer import Writer as Ros2Writer

from test_io_helpers import make_raw
from tiltlog.io import load_log
from tiltlog.io.writers import FLOAT64, IMU, JOINT_STATE
from tiltlog.sysid.identify import identify

EPOCH_NS = 1_700_000_000_123_456_789  # 2023-11-14, not on a whole second
_DIGITS = {"s": 9, "ms": 6, "us": 3, "ns": 0}


def _ns(raw):
    return {c: np.rint(ch.t_s * 1e9).astype(np.int64) for c, ch in raw.items()}


def _decimal(ns: int, unit: str, digits: int) -> str:
    """``ns`` written in ``unit`` with ``digits`` decimals, exactly (integer arithmetic)."""
    per = {"s": 10**9, "ms": 10**6, "us": 10**3, "ns": 1}[unit]
    sign = "-" if ns < 0 else ""
    q, r = divmod(abs(ns), per)
    if unit == "ns":
        return sign + str(q)
    frac = f"{r:0{len(str(per)) - 1}d}"[:digits]
    return f"{sign}{q}.{frac}" if digits else f"{sign}{q}"


def write_csv(path, raw, offset_ns, unit, digits):
    """A sparse multi-rate CSV with one time column in ``unit``, written from integer ns."""
    stamps = _ns(raw)
    names = list(raw)
    union = np.unique(np.concatenate(list(stamps.values())))
    cells = {c: dict(zip(stamps[c].tolist(), map(repr, raw[c].values.tolist()))) for c in names}
    lines = [f"time_{unit}," + ",".join(names)]
    for t in union.tolist():
        lines.append(",".join([_decimal(t + offset_ns, unit, digits)] + [cells[c].get(t, "") for c in names]))
    path.write_text("\n".join(lines) + "\n")
    return path


def write_json_mcap(path, raw, offset_ns, latency_ns=1_500_000):
    """JSON MCAP with header stamps; log time = stamp + latency, publish time = stamp + 2 latency (jittered)."""
    rng = np.random.default_rng(3)
    stamps = _ns(raw)
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("x/Sample", "jsonschema", b"{}")
        for c, ch in raw.items():
            cid = w.register_channel(f"/{c}", "json", sid)
            jitter = rng.integers(0, 200_000, ch.values.size)
            for ns, v, j in zip((stamps[c] + offset_ns).tolist(), ch.values.tolist(), jitter.tolist()):
                msg = {"header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}}, "value": v}
                w.add_message(cid, log_time=ns + latency_ns + j, data=json.dumps(msg).encode(),
                              publish_time=ns + 2 * latency_ns + j)
        w.finish()
    return path


def write_ros2_mcap(path, raw, offset_ns):
    """ROS 2 CDR: Imu (gyro, rad/s), JointState (encoder, rad), Float64 tilt; header stamps from integer ns."""
    stamps = _ns(raw)
    with open(path, "wb") as f:
        w = Ros2Writer(f)
        imu = w.register_msgdef("sensor_msgs/msg/Imu", IMU)
        js = w.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        f64 = w.register_msgdef("std_msgs/msg/Float64", FLOAT64)
        for c, ch in raw.items():
            for ns, v in zip((stamps[c] + offset_ns).tolist(), ch.values.tolist()):
                head = {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": "imu"}
                if c == "gyro":
                    msg, schema, topic = {"header": head, "angular_velocity": {"x": 0.0, "y": np.deg2rad(v), "z": 0.0},
                                          "orientation": {"w": 1.0}}, imu, "/imu/data"
                elif c == "encoder":
                    msg, schema, topic = {"header": head, "name": ["pivot"], "position": [np.deg2rad(v)]}, js, "/joint_states"
                else:
                    msg, schema, topic = {"data": v}, f64, f"/{c}"
                w.write_message(topic, schema, msg, log_time=ns + 10**6, publish_time=ns + 10**6)
        w.finish()
    return path


def assert_same_log(a, b):
    assert a.sample_rate_hz == pytest.approx(b.sample_rate_hz, rel=1e-12)
    assert a.n_samples == b.n_samples
    for name in ("t_s", "tilt_deg", "gyro_dps", "encoder_deg"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-9, atol=1e-12, err_msg=name)
    np.testing.assert_array_equal(a.tilt_new, b.tilt_new)
    for c, info in a.channels.items():
        assert info.rate_hz == pytest.approx(b.channels[c].rate_hz, rel=1e-9)
        assert info.update_rate_hz == pytest.approx(b.channels[c].update_rate_hz, rel=1e-9)
        assert info.held_fraction == b.channels[c].held_fraction


@pytest.fixture(scope="module")
def raw():
    # whole-millisecond stamps (50 / 500 / 1000 Hz) so that 3-decimal seconds are exact, plus 1 us jitter
    return make_raw(seed=11, dur_s=40.0, rates={"tilt": 50.0, "encoder": 500.0}, channels=("tilt", "gyro", "encoder"))


@pytest.fixture(scope="module")
def raw_ns():
    # nanosecond-jittered stamps: only text parsing digit by digit keeps them at 1.7e9 s
    return make_raw(seed=12, dur_s=6.0, jitter_ns=40_000, channels=("tilt", "gyro", "encoder"))


@pytest.mark.parametrize("unit,digits", [("s", 9), ("ms", 6), ("us", 3), ("ns", 0)])
def test_csv_every_unit_is_independent_of_the_origin(tmp_path, raw_ns, unit, digits):
    a = load_log(write_csv(tmp_path / "zero.csv", raw_ns, 0, unit, digits))
    b = load_log(write_csv(tmp_path / "epoch.csv", raw_ns, EPOCH_NS, unit, digits))
    assert_same_log(a, b)
    assert 0.0 < a.tilt_new.mean() < 0.5  # 75 Hz tilt on the 500 Hz grid: the hold pattern is there to lose


@pytest.mark.parametrize("source", ["header", "log", "publish"])
def test_mcap_every_time_source_is_independent_of_the_origin(tmp_path, raw_ns, source):
    a = load_log(write_json_mcap(tmp_path / "zero.mcap", raw_ns, 0), time_source=source)
    b = load_log(write_json_mcap(tmp_path / "epoch.mcap", raw_ns, EPOCH_NS), time_source=source)
    assert a.time_source.kind == source
    assert_same_log(a, b)


def test_ros2_header_stamps_are_independent_of_the_origin(tmp_path, raw_ns):
    a = load_log(write_ros2_mcap(tmp_path / "zero.mcap", raw_ns, 0))
    b = load_log(write_ros2_mcap(tmp_path / "epoch.mcap", raw_ns, EPOCH_NS))
    assert "header" in dict(a.time_source.by_kind)
    assert_same_log(a, b)


@pytest.mark.parametrize("fmt", ["csv", pytest.param("mcap", marks=pytest.mark.slow)])
def test_identification_is_independent_of_the_origin(tmp_path, raw, fmt):
    if fmt == "csv":
        logs = [load_log(write_csv(tmp_path / f"{o}.csv", raw, o, "s", 3)) for o in (0, EPOCH_NS - EPOCH_NS % 10**6)]
    else:
        logs = [load_log(write_json_mcap(tmp_path / f"{o}.mcap", raw, o)) for o in (0, EPOCH_NS)]
    assert_same_log(*logs)
    a, b = (identify(log).to_dict() for log in logs)
    for key in ("delay_s", "group_delay_s", "bandwidth_hz", "gyro_bias_dps", "gyro_lag_s"):
        assert a[key] == pytest.approx(b[key], rel=1e-9), key
    assert a["delay_samples"] == b["delay_samples"]
    assert 0.2 < a["group_delay_s"] < 0.45  # the generator's 0.3 s delay plus the hold: identify did run
