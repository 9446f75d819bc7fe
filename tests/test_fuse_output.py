"""``fuse -o``: estimates back into the user's tools, on the source's clock (MCAP JSON / ROS 2, --append, CSV)."""

import json
import shutil

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2Writer

import tiltlog
from tiltlog.io.ros2_msgs import FLOAT64, IMU, JOINT_STATE
from tiltlog.io.writers import _ros2_message, seconds_to_ns
from tiltlog.simulate import RigConfig, simulate
from cli_run import run

#: 2024-01-01T00:00:00Z plus an odd number of ns: not representable as float64 seconds.
T0_NS = 1_704_067_200_123_456_789


@pytest.fixture(scope="module")
def rec():
    return simulate(RigConfig(profile="swing", duration_s=32.0, seed=3))


def _bag(path, rec, ros2: bool) -> dict[str, np.ndarray]:
    """A 2024 bag of ``rec`` with exact integer-ns stamps; returns each topic's log times."""
    times = {}
    with open(path, "wb") as f:
        if ros2:
            w = Ros2Writer(f)
            defs = {"gyro": ("/imu/data", "sensor_msgs/msg/Imu", IMU),
                    "encoder": ("/joint_states", "sensor_msgs/msg/JointState", JOINT_STATE),
                    "tilt": ("/tilt/pitch_deg", "std_msgs/msg/Float64", FLOAT64)}
            schemas = {c: w.register_msgdef(d[1], d[2]) for c, d in defs.items()}
            for c, (topic, _, _) in defs.items():
                ch = rec.channels[c]
                ns = T0_NS + seconds_to_ns(ch.t_s)
                times[topic] = ns
                for t_ns, v in zip(ns.tolist(), ch.values.tolist()):
                    w.write_message(topic, schemas[c], _ros2_message(c, t_ns, v), log_time=t_ns, publish_time=t_ns)
        else:
            w = Writer(f)
            w.start(profile="", library="test")
            sid = w.register_schema("tiltlog/Sample", "jsonschema", b'{"type": "object"}')
            for c in ("tilt", "gyro", "encoder"):
                cid = w.register_channel(f"/{c}", "json", sid)
                ch = rec.channels[c]
                ns = T0_NS + seconds_to_ns(ch.t_s)
                times[f"/{c}"] = ns
                for t_ns, v in zip(ns.tolist(), ch.values.tolist()):
                    sec, nsec = divmod(t_ns, 1_000_000_000)
                    msg = json.dumps({"stamp": {"sec": sec, "nanosec": nsec}, "value": v}).encode()
                    w.add_message(cid, log_time=t_ns, data=msg, publish_time=t_ns)
        w.finish()
    return times


def _messages(path, decoded=False):
    with open(path, "rb") as f:
        if decoded:
            return [(ch.topic, m.log_time, m.publish_time, d)
                    for _, ch, m, d in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
        reader = make_reader(f)
        return [(sch, ch, m) for sch, ch, m in reader.iter_messages(log_time_order=True)]


def test_json_estimate_keeps_the_2024_clock_and_names_fields_and_units(rec, tmp_path):
    bag = tmp_path / "run.mcap"
    times = _bag(bag, rec, ros2=False)
    out = tmp_path / "est.mcap"
    run("fuse", bag, "--method", "paper", "-o", out)
    log = tiltlog.load(bag)
    assert log.t0_ns == T0_NS
    msgs = _messages(out)
    assert {ch.topic for _, ch, _ in msgs} == {"/tiltlog/paper"}
    got = np.array([m.log_time for _, _, m in msgs])
    np.testing.assert_array_equal(got, times["/gyro"][: got.size])   # the source sample's time, to the ns
    assert got.size == log.n_samples
    sch = msgs[0][0]
    schema = json.loads(sch.data)
    assert sch.encoding == "jsonschema" and schema["title"] == "tiltlog/Estimate"
    assert schema["properties"]["theta_deg"]["unit"] == "deg" and schema["properties"]["bias_dps"]["unit"] == "deg/s"
    first = json.loads(msgs[3][2].data)
    assert first["stamp"]["sec"] * 1_000_000_000 + first["stamp"]["nanosec"] == int(got[3])
    est = tiltlog.fuse(log, "paper").result.estimate
    np.testing.assert_allclose([json.loads(m.data)["theta_deg"] for _, _, m in msgs], est.theta_deg, rtol=0, atol=0)


def test_ros2_estimate_decodes_with_mcap_ros2_in_rep103_units(rec, tmp_path):
    bag = tmp_path / "run.mcap"
    times = _bag(bag, rec, ros2=True)
    out = tmp_path / "est.mcap"
    run("fuse", bag, "--method", "model", "-o", out, "--ros2")
    log = tiltlog.load(bag)
    est = tiltlog.fuse(log, "model").result.estimate
    msgs = _messages(out, decoded=True)
    by_topic = {}
    states = []
    for topic, lt, pt, d in msgs:
        assert lt == pt
        if topic == "/tiltlog/model/joint_state":  # the stamped estimate: header stamp = log time
            states.append((lt, d.header.stamp.sec * 1_000_000_000 + d.header.stamp.nanosec, list(d.name),
                           d.position[0], d.velocity[0]))
            continue
        by_topic.setdefault(topic, []).append((lt, d.data))
    assert set(by_topic) == {"/tiltlog/model/angle", "/tiltlog/model/bias", "/tiltlog/model/gyro_corrected"}
    assert [s[0] for s in states] == [s[1] for s in states] == [x[0] for x in by_topic["/tiltlog/model/angle"]]
    assert all(s[2] == ["model"] for s in states)
    np.testing.assert_array_equal([s[3] for s in states], [x[1] for x in by_topic["/tiltlog/model/angle"]])
    np.testing.assert_array_equal([s[4] for s in states], [x[1] for x in by_topic["/tiltlog/model/gyro_corrected"]])
    t = np.array([x[0] for x in by_topic["/tiltlog/model/angle"]])
    np.testing.assert_array_equal(t, times["/imu/data"][: t.size])  # header stamps of the gyro = the grid
    np.testing.assert_allclose([x[1] for x in by_topic["/tiltlog/model/angle"]], np.radians(est.theta_deg),
                               rtol=1e-15)
    np.testing.assert_allclose([x[1] for x in by_topic["/tiltlog/model/bias"]], np.radians(est.bias_dps),
                               rtol=1e-15)
    with open(out, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        assert sorted(s.name for s in reader.get_summary().schemas.values()) == ["sensor_msgs/msg/JointState",
                                                                                 "std_msgs/msg/Float64"]


def test_append_copies_the_source_and_adds_the_estimate_topics(rec, tmp_path):
    bag = tmp_path / "run.mcap"
    _bag(bag, rec, ros2=True)
    before = bag.read_bytes()
    out = tmp_path / "with_estimate.mcap"
    run("fuse", bag, "--method", "horizon", "-o", out, "--ros2", "--append")
    assert bag.read_bytes() == before
    src = [(ch.topic, m.log_time, m.data) for _, ch, m in _messages(bag)]
    copy = [(ch.topic, m.log_time, m.data) for _, ch, m in _messages(out)]
    est_topics = {"/tiltlog/horizon/angle", "/tiltlog/horizon/bias", "/tiltlog/horizon/joint_state"}
    assert [x for x in copy if x[0] not in est_topics] == src          # every source message, bytes and times
    assert {x[0] for x in copy} - {x[0] for x in src} == est_topics
    assert [x[1] for x in copy] == sorted(x[1] for x in copy)            # merged in log-time order
    decoded = _messages(out, decoded=True)                               # the copy still decodes as ROS 2
    assert len(decoded) == len(copy)
    # -o the source itself would replace it: refused, exit 2, source untouched
    same = tmp_path / "same.mcap"
    shutil.copy(bag, same)
    res = run("fuse", same, "--method", "horizon", "-o", same, "--append", ok=False)
    assert res.exit_code == 2 and same.read_bytes() == before


def test_append_and_ros2_need_an_mcap(tmp_path):
    res = run("fuse", "sample_logs/swing.csv", "-o", tmp_path / "e.csv", "--ros2", ok=False)
    assert res.exit_code == 2
    res = run("fuse", "sample_logs/swing.csv", "-o", tmp_path / "e.mcap", "--append", ok=False)
    assert res.exit_code == 2 and not (tmp_path / "e.mcap").exists()


def test_csv_from_mcap_has_the_source_ns_and_every_quantity(rec, tmp_path):
    bag = tmp_path / "run.mcap"
    times = _bag(bag, rec, ros2=False)
    out = tmp_path / "est.csv"
    run("fuse", bag, "--method", "model", "-o", out)
    df = pd.read_csv(out)
    assert list(df.columns) == ["time_ns", "theta_deg", "bias_dps", "gyro_corrected_dps"]
    np.testing.assert_array_equal(df["time_ns"].to_numpy(), times["/gyro"][: len(df)])


def test_csv_keeps_an_integer_ms_column(rec, tmp_path):
    src = tmp_path / "ms.csv"
    t_ms = np.rint(rec.channels["gyro"].t_s * 1000).astype(np.int64) + 5_000
    pd.DataFrame({"time_ms": t_ms, "tilt_deg": rec.channels["tilt"].values, "gyro_dps": rec.channels["gyro"].values,
                  "encoder_deg": rec.channels["encoder"].values}).to_csv(src, index=False)
    out = tmp_path / "est.csv"
    run("fuse", src, "--method", "cf", "-o", out)
    df = pd.read_csv(out)
    # cf has no bias state (eq. 34-35 is a linear mix of tilt and gyro integral): only the angle
    assert list(df.columns) == ["time_ms", "theta_deg"]
    assert df["time_ms"].dtype.kind == "i"
    np.testing.assert_array_equal(df["time_ms"].to_numpy(), t_ms[: len(df)])
