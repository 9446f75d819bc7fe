"""MCAP reader: discovery, field paths, time sources, truncated files, bad files."""

import json

import numpy as np
import pytest
from mcap.writer import Writer
from numpy.testing import assert_allclose

from test_io_helpers import make_raw, sha256
from tiltlog.errors import ChannelNotFound, LogFormatError, UnitError
from tiltlog.io import load_log, read_channels
from tiltlog.io.spec import parse_spec
from tiltlog.io.writers import write_channels


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("mcap")
    raw = make_raw(seed=7, dur_s=4.0, channels=("tilt", "gyro", "encoder"))
    write_channels(d / "j.mcap", raw, "mcap")
    write_channels(d / "r.mcap", raw, "ros2")
    return raw, d / "j.mcap", d / "r.mcap"


def write_custom(path, topics: dict, latency_ns=0):
    """A foreign JSON MCAP: topic -> (t_s, values, key, with_stamp)."""
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("x/Sample", "jsonschema", b"{}")
        for topic, (t, v, key, stamped) in topics.items():
            cid = w.register_channel(topic, "json", sid)
            for k, (ti, vi) in enumerate(zip(t.tolist(), v.tolist())):
                ns = round(ti * 1e9)
                lat = latency_ns(k) if callable(latency_ns) else latency_ns
                msg = {key: vi}
                if stamped:
                    msg["header"] = {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}}
                w.add_message(cid, log_time=ns + lat, data=json.dumps(msg).encode(), publish_time=ns + 2 * lat)
        w.finish()


def test_multirate_ros2(files):
    raw, _, ros = files
    log = load_log(ros)
    assert log.sample_rate_hz == 500.0
    assert log.channels["encoder"].rate_hz == 1000.0
    assert log.channels["tilt"].rate_hz == 75.0
    assert np.mean(np.diff(np.flatnonzero(log.tilt_new))) == pytest.approx(500 / 75, rel=0.01)
    assert log.truth_deg is None


def test_unknown_topic_lists_topics(files):
    _, _, ros = files
    with pytest.raises(ChannelNotFound, match=r"--map gyro=/imu/raw.angular_velocity.y: no such topic; topics are "
                       r"/imu/data \(sensor_msgs/msg/Imu\), /joint_states \(sensor_msgs/msg/JointState\), "
                       r"/tilt/pitch_deg \(std_msgs/msg/Float64\)"):
        read_channels(ros, parse_spec(["gyro=/imu/raw.angular_velocity.y"]))


def test_unknown_field_lists_fields(files):
    _, _, ros = files
    with pytest.raises(ChannelNotFound, match=r"/imu/data.angular_velocity: no field 'q'; fields are x, y, z"):
        read_channels(ros, parse_spec(["gyro=/imu/data.angular_velocity.q"]))
    with pytest.raises(ChannelNotFound, match=r"/joint_states.position\[3\]: index out of range \(length 1\)"):
        read_channels(ros, parse_spec(["encoder=/joint_states.position[3]"]))
    with pytest.raises(ChannelNotFound, match=r"/imu/data: no field 'angular_rate'; fields are header, orientation"):
        read_channels(ros, parse_spec(["gyro=/imu/data.angular_rate.y"]))


def test_unit_that_does_not_fit_is_an_error(files):
    _, _, ros = files
    with pytest.raises(UnitError, match="does not fit channel 'gyro'"):
        read_channels(ros, parse_spec(["gyro=/joint_states.position[0]"]))


def test_time_sources(tmp_path):
    t = np.arange(0, 4, 0.002)
    p = tmp_path / "c.mcap"
    write_custom(p, {"/gyro": (t, np.sin(t), "value", True), "/tilt": (t[::7], np.cos(t[::7]), "value", True)},
                 latency_ns=lambda k: 5_000_000 + 1_000 * k)  # a latency that grows by 1 us a message
    hdr, ts_h, _ = read_channels(p)
    log_, ts_l, _ = read_channels(p, time_source="log")
    pub, ts_p, _ = read_channels(p, time_source="publish")
    assert (ts_h.kind, ts_l.kind, ts_p.kind) == ("header", "log", "publish")
    k = np.arange(t.size)
    # times count from the first message (the common origin is subtracted in integer ns) ...
    assert hdr["gyro"].t_s[0] == 0.0 and log_["gyro"].t_s[0] == 0.0
    assert_allclose(hdr["gyro"].t_s, np.round(t * 1e9) / 1e9, atol=1e-12)
    assert_allclose(log_["gyro"].t_s - hdr["gyro"].t_s, 1e-6 * k, atol=1e-12)
    assert_allclose(pub["gyro"].t_s - hdr["gyro"].t_s, 2e-6 * k, atol=1e-12)

    # ... which is kept as t0_ns: the source clock is t0_ns + t_s
    def absolute(ch):
        return ch.t_s + ch.t0_ns * 1e-9

    assert_allclose(absolute(log_["gyro"]) - absolute(hdr["gyro"]), 0.005 + 1e-6 * k, atol=1e-9)
    assert_allclose(absolute(pub["gyro"]) - absolute(hdr["gyro"]), 0.010 + 2e-6 * k, atol=1e-9)
    with pytest.raises(UnitError, match="--time-source bogus|time source 'bogus'"):
        read_channels(p, time_source="bogus")


def test_header_time_source_without_header_is_an_error(tmp_path):
    t = np.arange(0, 3, 0.002)
    p = tmp_path / "c.mcap"
    write_custom(p, {"/gyro": (t, np.sin(t), "value", False), "/tilt": (t, np.cos(t), "value", False)})
    assert read_channels(p).time_source.kind == "log"
    with pytest.raises(LogFormatError, match="has no header.stamp; use --time-source log"):
        read_channels(p, time_source="header")


def test_discovery_of_other_names_and_ambiguity(tmp_path):
    t = np.arange(0, 3, 0.002)
    p = tmp_path / "c.mcap"
    write_custom(p, {"/sensors/pitch_deg": (t, np.cos(t), "data", False), "/gyro_rad_s": (t, np.sin(t), "data", False)})
    chans, _, _ = read_channels(p)
    assert chans["tilt"].source == "/sensors/pitch_deg.data" and chans["tilt"].unit == "deg"
    assert chans["gyro"].unit == "rad/s"
    assert_allclose(chans["gyro"].values, np.rad2deg(np.sin(t)), rtol=1e-15)
    q = tmp_path / "amb.mcap"
    write_custom(q, {"/tilt/a": (t, t, "data", False), "/tilt/b": (t, t, "data", False), "/gyro": (t, t, "data", False)})
    with pytest.raises(ChannelNotFound, match=r"ambiguous tilt channel: /tilt/a.data, /tilt/b.data"):
        read_channels(q)


def test_required_channel_missing_lists_topics(tmp_path):
    t = np.arange(0, 3, 0.002)
    p = tmp_path / "c.mcap"
    write_custom(p, {"/gyro": (t, t, "value", False), "/temperature": (t, t, "data", False)})
    with pytest.raises(ChannelNotFound, match=r"no tilt channel found; topics are /gyro \(x/Sample, 1500 msgs\), "
                       r"/temperature \(x/Sample, 1500 msgs\)"):
        load_log(p)


@pytest.mark.parametrize("which", ["json", "ros2"])
def test_truncated_mcap_is_read_as_far_as_it_goes(files, tmp_path, which):
    raw, js, ros = files
    src = js if which == "json" else ros
    data = src.read_bytes()
    p = tmp_path / "cut.mcap"
    p.write_bytes(data[: int(0.6 * len(data))])
    before = sha256(p)
    log = load_log(p)
    warn = [w for w in log.warnings if "truncated MCAP" in w]
    assert len(warn) == 1 and "read as far as it goes" in warn[0]
    n_total = sum(c.t_s.size for c in raw.values())
    n_got = int(warn[0].split(": ")[-1].split(" message")[0])
    assert 0.3 * n_total < n_got < 0.7 * n_total
    full = load_log(src)
    m = log.n_samples
    assert 0.3 * full.n_samples < m < 0.7 * full.n_samples
    assert_allclose(log.gyro_dps, full.gyro_dps[:m], rtol=1e-12)
    assert sha256(p) == before


def test_bad_magic(tmp_path):
    p = tmp_path / "fake.mcap"
    p.write_text("time_s,tilt_deg,gyro_dps\n0,1,2\n")
    with pytest.raises(LogFormatError, match=r"fake\.mcap: not an MCAP file \(bad magic\)"):
        load_log(p)


def test_map_time_is_rejected_for_mcap(files):
    _, js, _ = files
    with pytest.raises(UnitError, match="apply to CSV logs"):
        read_channels(js, parse_spec(["time=stamp"]))


def test_magic_then_garbage(tmp_path):
    p = tmp_path / "g.mcap"
    p.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 8)
    with pytest.raises(LogFormatError, match=r"g\.mcap: MCAP magic but no readable message"):
        load_log(p)
