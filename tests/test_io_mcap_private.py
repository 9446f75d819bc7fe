"""The private-API fast paths of mcap / mcap-ros2-support are taken on the installed versions."""

import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.version import Version

import tiltlog.io.mcap as mcap_reader
from test_io_helpers import make_raw
from tiltlog.io import cdr, load_log
from tiltlog.io.mcap_private import SUPPORTED, SkippingStreamReader, fast_paths
from tiltlog.io.ros2_msgs import IMU
from tiltlog.io.writers import write_channels

ROOT = Path(__file__).resolve().parent.parent


def test_installed_versions_are_in_the_pinned_range_and_both_fast_paths_are_on():
    paths = fast_paths()
    assert paths["skip_message_index"] is True
    assert paths["ros2_msgdef_parser"] is True
    deps = {Requirement(d).name: Requirement(d) for d in
            tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]}
    for name, spec in SUPPORTED.items():
        assert deps[name].specifier == Requirement(f"{name}{spec}").specifier, name
        assert Version(paths[name]) in deps[name].specifier, (name, paths[name])


@pytest.fixture(scope="module")
def ros2_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("priv") / "r.mcap"
    write_channels(p, make_raw(seed=4, dur_s=3.0, channels=("tilt", "gyro", "encoder")), "ros2")
    return p


def test_message_indexes_are_skipped_not_parsed(ros2_file):
    before = SkippingStreamReader.skipped
    load_log(ros2_file)
    assert SkippingStreamReader.skipped > before  # the writer's chunked file has message index records


def test_ros2_messages_take_the_vectorised_path(ros2_file, monkeypatch):
    assert cdr.compile_layout("sensor_msgs/msg/Imu", IMU) is not None

    def refuse(*a, **k):
        raise AssertionError("the generic decoder was used")

    monkeypatch.setattr(mcap_reader, "_extract_generic", refuse)
    log = load_log(ros2_file)  # every channel (Imu, JointState, Float64) through cdr.read_fields
    assert log.n_samples > 1000
