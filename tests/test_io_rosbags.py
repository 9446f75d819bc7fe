"""Bags written by ``rosbags`` (an independent client) in every storage tiltlog reads: rosbag2 MCAP and sqlite3,
message- and file-compressed, a lone .db3 / .mcap.zstd, ROS 1 -- the same channels, values and stamps."""

import numpy as np
import pytest

from cli_run import run
from rosbags_client import KINDS, T0_NS, recording, write_bag
from tiltlog.errors import LogFormatError
from tiltlog.io import load_log, read_channels
from tiltlog.io.formats import input_files, reader_for
from tiltlog.io.spec import parse_spec

PIVOT = parse_spec(["encoder=/joint_states.position[pivot]"])


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    d = tmp_path_factory.mktemp("rosbags")
    rec = recording()
    out = {k: write_bag(d / (f"{k}.bag" if k == "ros1" else k), k, rec) for k in KINDS}
    out["db3 file"] = out["sqlite3"] / "sqlite3.db3"
    out["mcap.zstd file"] = out["mcap-filezstd"] / "mcap-filezstd.mcap.zstd"
    return rec, out


def test_each_kind_has_its_reader(bags):
    _, out = bags
    got = {k: reader_for(p).name for k, p in out.items()}
    assert got == {"mcap": "mcap", "sqlite3": "rosbag2", "sqlite3-msgzstd": "rosbag2", "mcap-filezstd": "rosbag2",
                   "ros1": "rosbag1", "db3 file": "rosbag2", "mcap.zstd file": "mcap.zstd"}
    assert input_files(out["sqlite3"]) == [out["sqlite3"] / "metadata.yaml", out["sqlite3"] / "sqlite3.db3"]


@pytest.mark.parametrize("kind", [*KINDS, "db3 file", "mcap.zstd file"])
def test_values_and_header_stamps_as_written(bags, kind):
    rec, out = bags
    chans, tsrc, warnings = read_channels(out[kind], PIVOT)
    assert dict(tsrc.by_kind) == {"log": ("tilt",), "header": ("gyro", "encoder")}
    for name, key, scale in (("gyro", "gyro", 1.0), ("encoder", "encoder", 1.0), ("tilt", "tilt", 1.0)):
        t_ns, values = rec[key]
        ch = chans[name]
        # times: integer ns on the source's clock, to the nanosecond (t_s counts from t0_ns)
        np.testing.assert_array_equal(ch.t0_ns + np.rint(ch.t_s * 1e9).astype(np.int64), t_ns)
        np.testing.assert_allclose(ch.values, values * scale, rtol=0, atol=1e-9)
    assert chans["encoder"].source == "/joint_states.position[pivot] (joint 'pivot')"
    assert min(chans[c].t0_ns for c in chans) >= T0_NS


def test_every_kind_gives_the_same_log(bags):
    _, out = bags
    ref = load_log(out["mcap"], PIVOT)
    for kind, path in out.items():
        log = load_log(path, PIVOT)
        for name in ("t_s", "tilt_deg", "gyro_dps", "encoder_deg", "tilt_new"):
            np.testing.assert_array_equal(getattr(log, name), getattr(ref, name), err_msg=f"{kind} {name}")
        assert log.t0_ns == ref.t0_ns


@pytest.mark.parametrize("kind", ["sqlite3", "ros1", "mcap.zstd file"])
def test_info_all_lists_every_topic_and_field(bags, kind):
    _, out = bags
    res = run("info", out[kind], "--all", "--map", "encoder=/joint_states.position[pivot]")
    for text in ("/imu/data (sensor_msgs/msg/Imu", "/imu/data.angular_velocity.y", "/joint_states.position[pivot]",
                 "/tilt/pitch_deg.data", "/imu/data.orientation.w"):
        assert text in res.output, text


@pytest.mark.slow
def test_fuse_runs_on_a_sqlite3_bag(bags, tmp_path):
    _, out = bags
    res = run("fuse", out["sqlite3"], "--map", "encoder=/joint_states.position[pivot]", "--json")
    assert '"rms' in res.output


def test_what_tiltlog_does_not_read_names_the_converter(bags, tmp_path):
    bag = tmp_path / "odd"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: foo\n")
    with pytest.raises(LogFormatError, match="foo storage.*rosbags-convert"):
        read_channels(bag)
    bad = tmp_path / "cut.bag"
    bad.write_bytes(bags[1]["ros1"].read_bytes()[:300])
    with pytest.raises(LogFormatError, match="rosbags-convert"):
        read_channels(bad)
    res = run("info", bad, ok=False)
    assert res.exit_code == 2 and "rosbags-convert" in res.stderr and "Traceback" not in res.output + res.stderr


def test_plain_sqlite3_is_read_in_bulk_and_equals_rosbags_own_reading(bags, monkeypatch):
    import tiltlog.io.bags as bags_mod

    _, out = bags
    bulk = read_channels(out["sqlite3"], PIVOT)

    def no_rosbags(self, path):
        raise AssertionError("rosbags' reader used for a plain sqlite3 bag")

    monkeypatch.setattr(bags_mod.Rosbag2Reader, "_open", no_rosbags)
    assert read_channels(out["sqlite3"], PIVOT).channels.keys() == bulk.channels.keys()  # the bulk path was taken
    monkeypatch.undo()
    monkeypatch.setattr(bags_mod, "_sqlite_files", lambda path: None)  # rosbags' own message iteration
    generic = read_channels(out["sqlite3"], PIVOT)
    for c in bulk.channels:
        np.testing.assert_array_equal(bulk.channels[c].values, generic.channels[c].values)
        np.testing.assert_array_equal(bulk.channels[c].t_s, generic.channels[c].t_s)
    assert bulk.time_source == generic.time_source
