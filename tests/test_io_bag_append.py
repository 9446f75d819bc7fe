"""Estimates back into ROS bags by the book, checked by ``rosbags`` as an independent reader: ``--ros2`` as a
stamped sensor_msgs/JointState (header stamp = the source sample's time) besides Float64, ``--append`` on a bag
directory writes a new bag directory (metadata.yaml topics, counts, times, QoS), the source untouched."""

import hashlib

import numpy as np
import pytest
from mcap.reader import make_reader

import tiltlog
from cli_run import run
from rosbags_client import read_bag, recording, sensor_qos, write_bag
from tiltlog.io.estimates import estimate_times_ns

MAP = ("--map", "encoder=/joint_states.position[pivot]")
FUSE = ("--method", "paper", "--delay", "0")


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    d = tmp_path_factory.mktemp("append")
    rec = recording()
    return {k: write_bag(d / k, k, rec) for k in ("sqlite3", "mcap")}


def _digest(path):
    return {f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in sorted(path.iterdir())}


def _estimate(bag):
    log = tiltlog.load(bag, map=["encoder=/joint_states.position[pivot]"])
    est = tiltlog.fuse(log, "paper", delay_samples=0).result.estimate
    return estimate_times_ns(est.t_s, log.t0_ns), est


def _metadata(bag):
    from ruamel.yaml import YAML

    return YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def test_ros2_estimate_is_a_stamped_joint_state_rosbags_reads(source, tmp_path):
    out = tmp_path / "est.mcap"
    run("fuse", source["sqlite3"], *MAP, *FUSE, "--ros2", "-o", out)
    got = read_bag(out)
    assert got["/tiltlog/paper/joint_state"][0] == "sensor_msgs/msg/JointState"
    ns, est = _estimate(source["sqlite3"])
    states = got["/tiltlog/paper/joint_state"][1]
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in states])
    np.testing.assert_array_equal(stamps, ns)                                    # the source samples' stamps
    np.testing.assert_array_equal([t for t, _ in states], ns)                    # = log time
    assert all(list(m.name) == ["paper"] for _, m in states)
    np.testing.assert_allclose([m.position[0] for _, m in states], np.radians(est.theta_deg), rtol=1e-15)
    rate = est.quantities().get("gyro_corrected_dps")
    if rate is None:
        assert all(len(m.velocity) == 0 for _, m in states)
    else:
        np.testing.assert_allclose([m.velocity[0] for _, m in states], np.radians(rate), rtol=1e-15)
    angle = got["/tiltlog/paper/angle"][1]                                       # Float64 besides it
    np.testing.assert_allclose([m.data for _, m in angle], np.radians(est.theta_deg), rtol=1e-15)
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert all("offered_qos_profiles" in c.metadata for c in summary.channels.values())
        names = [s.name for s in summary.schemas.values()]
        assert sorted(names) == ["sensor_msgs/msg/JointState", "std_msgs/msg/Float64"]


@pytest.mark.parametrize("kind", ["sqlite3", pytest.param("mcap", marks=pytest.mark.slow)])
def test_append_on_a_bag_directory_writes_a_new_bag_directory(source, tmp_path, kind):
    src = source[kind]
    before = _digest(src)
    out = tmp_path / "with_estimate"
    run("fuse", src, *MAP, *FUSE, "--ros2", "--append", "-o", out)
    assert _digest(src) == before                                                # the source untouched
    assert sorted(f.suffix for f in out.iterdir()) == sorted([".yaml", ".db3" if kind == "sqlite3" else ".mcap"])
    original, copy = read_bag(src), read_bag(out)
    for topic, (msgtype, msgs) in original.items():                              # every source message, times too
        assert copy[topic][0] == msgtype
        assert [t for t, _ in copy[topic][1]] == [t for t, _ in msgs]
    ns, est = _estimate(src)
    states = copy["/tiltlog/paper/joint_state"][1]
    np.testing.assert_array_equal([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in states], ns)
    np.testing.assert_allclose([m.position[0] for _, m in states], np.radians(est.theta_deg), rtol=1e-15)
    meta = _metadata(out)
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts == {**{t: len(m) for t, (_, m) in original.items()},
                      **{t: len(ns) for t in ("/tiltlog/paper/joint_state", "/tiltlog/paper/angle",
                                              "/tiltlog/paper/bias")}}
    assert meta["message_count"] == sum(counts.values())
    first = min(min(t for t, _ in m) for _, m in copy.values())
    last = max(max(t for t, _ in m) for _, m in copy.values())
    assert meta["starting_time"]["nanoseconds_since_epoch"] == first
    assert meta["duration"]["nanoseconds"] in (last - first, last - first + 1)
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
           for t in meta["topics_with_message_count"]}
    assert qos["/imu/data"] and qos["/imu/data"][0]["reliability"] == "best_effort"   # the source's kept
    assert qos["/tiltlog/paper/joint_state"][0]["reliability"] == "reliable"
    # the copy reads in tiltlog as the source did, with the estimate topics beside
    a = tiltlog.load(src, map=["encoder=/joint_states.position[pivot]"])
    b = tiltlog.load(out, map=["encoder=/joint_states.position[pivot]"])
    np.testing.assert_array_equal(a.gyro_dps, b.gyro_dps)
    assert sensor_qos().depth == 5


def test_a_json_estimate_never_goes_into_a_ros2_bag(source, tmp_path):
    res = run("fuse", source["mcap"], *MAP, *FUSE, "--append", "-o", tmp_path / "x", ok=False)
    assert res.exit_code == 2 and "--ros2" in res.stderr and not (tmp_path / "x").exists()
    lone = source["mcap"] / "mcap.mcap"
    res = run("fuse", lone, *MAP, *FUSE, "--append", "-o", tmp_path / "x.mcap", ok=False)
    assert res.exit_code == 2 and "profile ros2" in res.stderr and not (tmp_path / "x.mcap").exists()
    res = run("fuse", source["sqlite3"], *MAP, *FUSE, "--ros2", "--append", "-o", source["mcap"], ok=False)
    assert res.exit_code == 2 and ("exists" in res.stderr or "is a directory" in res.stderr)


def test_append_to_a_lone_mcap_reuses_schemas_and_keeps_the_rosbag2_record_true(source, tmp_path):
    from ruamel.yaml import YAML

    lone = source["mcap"] / "mcap.mcap"
    out = tmp_path / "copy.mcap"
    run("fuse", lone, *MAP, *FUSE, "--ros2", "--append", "-o", out)
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        names = [s.name for s in summary.schemas.values()]
        assert sorted(names) == sorted(set(names))                                # one Float64, one JointState
        counts = summary.statistics.channel_message_counts
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    assert "rosbag2" in meta                                                      # rosbags writes one
    if "rosbag2" in meta:
        info = YAML(typ="safe").load(meta["rosbag2"]["serialized_metadata"])
        listed = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
        held = {summary.channels[c].topic: n for c, n in counts.items()}
        assert listed == held and info["message_count"] == sum(held.values())
    assert set(read_bag(out)) >= {"/tiltlog/paper/joint_state", "/imu/data"}
