"""ROS 2 bags as recorded: JointState joints by name, PlotJuggler paths, rosbag2 directories, info --all.

The files are real MCAP written with ``mcap_ros2``'s writer (CDR) and ``mcap``'s (JSON).
"""

import json

import numpy as np
import pytest
from click.testing import CliRunner
from mcap.writer import Writer
from mcap_ros2.writer import Writer as Ros2Writer

from test_io_helpers import make_raw
from tiltlog.cli import cli
from tiltlog.errors import ChannelNotFound, LogFormatError
from tiltlog.io import load_log
from tiltlog.io.spec import parse_spec
from tiltlog.io.writers import FLOAT64, IMU, JOINT_STATE

METADATA = """rosbag2_bagfile_information:
  version: 5
  storage_identifier: mcap
  duration:
    nanoseconds: 8000000000
  starting_time:
    nanoseconds_since_epoch: 1700000000000000000
  message_count: {count}
  topics_with_message_count:
    - topic_metadata:
        name: /imu/data
        type: sensor_msgs/msg/Imu
        serialization_format: cdr
        offered_qos_profiles: "- history: 3\\n  depth: 0\\n  reliability: 1\\n"
      message_count: 4000
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
{files}
  files:
{entries}
"""
T0 = 1_700_000_000_000_000_000


def _raw():
    return make_raw(seed=5, dur_s=8.0, rates={"gyro": 500.0, "encoder": 250.0}, channels=("tilt", "gyro", "encoder"))


def _messages(raw):
    """(t_ns, topic, kind, msg) in time order: Imu on y, JointState [wheel, pivot], Float64 tilt."""
    out = []
    for c, ch in raw.items():
        for t, v in zip(np.rint(ch.t_s * 1e9).astype(np.int64).tolist(), ch.values.tolist()):
            ns = T0 + t
            head = {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": "base"}
            if c == "gyro":
                out.append((ns, "/imu/data", "imu", {"header": head, "orientation": {"w": 1.0},
                                                     "angular_velocity": {"x": 0.0, "y": np.deg2rad(v), "z": 0.01}}))
            elif c == "encoder":
                out.append((ns, "/joint_states", "js", {"header": head, "name": ["wheel", "pivot"],
                                                        "position": [123.0 + 1e-3 * t / 1e6, np.deg2rad(v)],
                                                        "velocity": [], "effort": []}))
            else:
                out.append((ns, "/tilt", "f64", {"data": v}))
    out.sort(key=lambda m: m[0])
    return out


def write_bag(path, msgs):
    with open(path, "wb") as f:
        w = Ros2Writer(f)
        s = {"imu": w.register_msgdef("sensor_msgs/msg/Imu", IMU),
             "js": w.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE),
             "f64": w.register_msgdef("std_msgs/msg/Float64", FLOAT64)}
        for ns, topic, kind, msg in msgs:
            w.write_message(topic, s[kind], msg, log_time=ns, publish_time=ns)
        w.finish()
    return path


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    d = tmp_path_factory.mktemp("bags")
    raw = _raw()
    msgs = _messages(raw)
    return raw, msgs, write_bag(d / "one.mcap", msgs)


def test_joint_state_defaults_to_index_0_and_says_which_joint(bag):
    _, _, path = bag
    log = load_log(path)
    assert log.channels["encoder"].source == "/joint_states.position[0] (joint 'wheel')"
    w = [x for x in log.warnings if "joints" in x]
    assert len(w) == 1 and "'wheel', 'pivot'" in w[0] and "--map encoder=/joint_states.position[pivot]" in w[0]


@pytest.mark.parametrize("source", ["/joint_states.position[pivot]", "/joint_states.position[1]",
                                    "/joint_states/position/pivot", "/joint_states/position/1",
                                    "/joint_states/pivot/position", "/joint_states/position[1]"])
def test_joint_by_name_and_plotjuggler_paths(bag, source):
    raw, _, path = bag
    log = load_log(path, parse_spec([f"encoder={source}"]))
    assert "(joint 'pivot')" in log.channels["encoder"].source
    assert not any("joints" in x for x in log.warnings)  # chosen on purpose: no warning
    np.testing.assert_allclose(log.channels["encoder"].max, raw["encoder"].values.max(), rtol=1e-12)


def test_plotjuggler_slash_path_for_the_gyro(bag):
    raw, _, path = bag
    a = load_log(path, parse_spec(["gyro=/imu/data/angular_velocity/y"]))
    b = load_log(path, parse_spec(["gyro=/imu/data.angular_velocity.y"]))
    np.testing.assert_array_equal(a.gyro_dps, b.gyro_dps)


def test_unknown_joint_and_index_out_of_range_list_the_joints(bag):
    _, _, path = bag
    with pytest.raises(ChannelNotFound, match="no joint 'elbow'; the joints are 'wheel', 'pivot'"):
        load_log(path, parse_spec(["encoder=/joint_states.position[elbow]"]))
    with pytest.raises(ChannelNotFound, match=r"position\[2\]: index out of range \(length 2\); the joints are 'wheel', 'pivot' \(by name: \[pivot\]\)"):
        load_log(path, parse_spec(["encoder=/joint_states/position/2"]))


def test_rosbag2_directory_split_in_two_files_reads_as_one(bag, tmp_path):
    raw, msgs, path = bag
    d = tmp_path / "rosbag2_2023_11_14-22_13_20"
    d.mkdir()
    half = len(msgs) // 2
    # listed in metadata.yaml order; the names sort the other way, so the order must come from the YAML
    write_bag(d / "b_0.mcap", msgs[:half])
    write_bag(d / "a_1.mcap", msgs[half:])
    files = ["b_0.mcap", "a_1.mcap"]
    (d / "metadata.yaml").write_text(METADATA.format(
        count=len(msgs), files="\n".join(f"    - {f}" for f in files),
        entries="\n".join(f"    - path: {f}\n      message_count: 1" for f in files)))
    spec = parse_spec(["encoder=/joint_states.position[pivot]"])
    a, b = load_log(path, spec), load_log(d, spec)
    for name in ("t_s", "tilt_deg", "gyro_dps", "encoder_deg"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert b.channels["gyro"].n_samples == raw["gyro"].values.size
    (d / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  storage_identifier: sqlite3\n")
    with pytest.raises(LogFormatError, match="rosbags-convert"):
        load_log(d)
    (d / "metadata.yaml").unlink()  # without metadata: the .mcap files in name order; messages in log-time order
    np.testing.assert_array_equal(load_log(d, spec).gyro_dps, a.gyro_dps)


def test_directory_that_is_no_bag(tmp_path):
    with pytest.raises(LogFormatError, match="not a rosbag2"):
        load_log(tmp_path)


def test_info_all_lists_every_topic_and_field_with_rates(bag):
    _, _, path = bag
    res = CliRunner().invoke(cli, ["info", str(path), "--all"])
    assert res.exit_code == 0, res.output
    out = res.output
    for text in ("/imu/data (sensor_msgs/msg/Imu", "/imu/data.angular_velocity.y", "/joint_states.position[pivot]",
                 "/joint_states.position[wheel]", "/tilt.data", "/imu/data.orientation_covariance[0..8]"):
        assert text in out, text
    line = next(x for x in out.splitlines() if x.strip().startswith("/imu/data.angular_velocity.x"))
    assert line.rstrip().endswith("constant")
    rate_line = out.splitlines()[out.splitlines().index(next(x for x in out.splitlines() if "(sensor_msgs/msg/Imu" in x)) + 1]
    assert float(rate_line.split()[1]) == pytest.approx(500.0, rel=1e-3)
    js = CliRunner().invoke(cli, ["info", str(path), "--all", "--json"])
    topics = {t["topic"]: t for t in json.loads(js.stdout)["all"]}
    assert topics["/joint_states"]["n_messages"] == 2000
    pivot = next(f for f in topics["/joint_states"]["fields"] if f["path"].endswith("[pivot]"))
    assert pivot["max"] > 0.3  # radians of a 25 deg swing


def test_info_all_on_csv_and_when_channels_are_not_found(tmp_path):
    t = np.arange(2000) / 500.0
    p = tmp_path / "x.csv"
    lines = ["time_s,ax,ay,az,enc"] + [f"{a!r},{np.sin(a)!r},0.0,{np.cos(a)!r},{a!r}" for a in t.tolist()]
    p.write_text("\n".join(lines) + "\n")
    res = CliRunner().invoke(cli, ["info", str(p), "--all"])
    assert res.exit_code == 2  # no tilt / gyro column ...
    assert "column 'ay'" in res.output and "no tilt or gyro column" in res.output  # ... but the listing is shown
    ay = next(x for x in res.output.splitlines() if "column 'ay'" in x)
    assert ay.rstrip().endswith("constant") and "500" in ay


def test_json_mcap_joint_state_by_name(tmp_path):
    raw = _raw()
    p = tmp_path / "j.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("sensor_msgs/msg/JointState", "jsonschema", b"{}")
        ids = {}
        for ns, topic, kind, msg in _messages(raw):
            if topic not in ids:
                ids[topic] = w.register_channel(topic, "json", sid)
            w.add_message(ids[topic], log_time=ns, publish_time=ns, data=json.dumps(msg).encode())
        w.finish()
    log = load_log(p, parse_spec(["encoder=/joint_states.position[pivot]", "gyro=/imu/data.angular_velocity.y",
                                  "tilt=/tilt.data"], ["gyro=rad/s"]))
    np.testing.assert_allclose(log.channels["encoder"].max, raw["encoder"].values.max(), rtol=1e-12)


@pytest.mark.parametrize("source,said", [
    ("/joint_states.name", r"/joint_states.name is not a number \(it is a list of 2 str \('wheel', 'pivot'\)\); "
                           r"numeric fields beside it: position; a joint by name: /joint_states.position\[pivot\]$"),
    ("/joint_states.position", r"/joint_states.position is a list of 2 float \(.*\), not one number; pick one, "
                               r"e.g. /joint_states.position\[0\]$"),
    ("/joint_states.header", r"it is a message with fields stamp, frame_id\); numeric fields beside it: position"),
])
def test_a_field_that_is_no_number_says_what_it_is_and_what_is_beside_it(bag, source, said):
    with pytest.raises(ChannelNotFound, match=said):
        load_log(bag[2], parse_spec([f"encoder={source}"]))
