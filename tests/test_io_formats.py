"""The reader registry (tiltlog.io.formats): one dispatch for every command and ``info --all``, typed time sources."""

import numpy as np
import pytest

from test_io_helpers import make_raw
from tiltlog.errors import LogFormatError, UnitError
from tiltlog.io import read_channels
from tiltlog.io.formats import READERS, Reader, input_files, list_log, reader_for
from tiltlog.io.estimates import csv_time_column
from tiltlog.io.writers import write_channels
from tiltlog.log import TimeSource


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("formats")
    raw = make_raw(seed=3, dur_s=2.0, rates={"gyro": 200.0, "encoder": 100.0}, channels=("tilt", "gyro", "encoder"))
    out = {}
    for fmt, name in (("csv", "a.csv"), ("mcap", "a.mcap"), ("ros2", "b.mcap")):
        write_channels(d / name, raw, fmt)
        out[fmt] = d / name
    bag = d / "bag"
    bag.mkdir()
    (bag / "bag_0.mcap").write_bytes(out["ros2"].read_bytes())
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  storage_identifier: mcap\n"
                                       "  relative_file_paths:\n    - bag_0.mcap\n")
    out["dir"] = bag
    return out


def test_every_reader_is_a_reader_and_the_registry_picks_by_content(logs, tmp_path):
    assert all(isinstance(r, Reader) for r in READERS)
    assert [reader_for(logs[k]).name for k in ("csv", "mcap", "ros2", "dir")] == ["csv", "mcap", "mcap", "mcap"]
    renamed = tmp_path / "log.txt"  # content decides, not the name
    renamed.write_bytes(logs["mcap"].read_bytes())
    assert reader_for(renamed).name == "mcap"


@pytest.mark.parametrize("name, data, match", [
    ("missing.csv", None, "no such file"), ("empty.csv", b"", "empty file"),
    ("bad.mcap", b"not an mcap at all", "bad magic"), ("", None, "not a rosbag2"),
])
def test_what_no_reader_takes_is_one_line(tmp_path, name, data, match):
    if data is not None:
        (tmp_path / name).write_bytes(data)
    with pytest.raises(LogFormatError, match=match):
        reader_for(tmp_path / name)


def test_a_bag_directory_consists_of_its_metadata_and_storage_files(logs):
    assert input_files(logs["dir"]) == [logs["dir"] / "metadata.yaml", logs["dir"] / "bag_0.mcap"]
    assert input_files(logs["csv"]) == [logs["csv"]]


def test_time_sources_are_typed_and_said_for_people(logs):
    csv = read_channels(logs["csv"]).time_source
    assert (csv.kind, csv.column, csv.unit, csv.inferred_step) == ("column", "time_s", "s", None)
    assert str(csv) == "column 'time_s' (s)" and csv_time_column(csv) == ("time_s", "s")
    ros = read_channels(logs["ros2"]).time_source
    assert ros.kind == "mixed" and ros.is_clock_ns and csv_time_column(ros) == ("time_ns", "ns")
    assert dict(ros.by_kind)["header"] == ("gyro", "encoder")
    assert read_channels(logs["mcap"], time_source="log").time_source == TimeSource("log")
    assert not TimeSource() and csv_time_column(TimeSource("simulated")) == ("time_s", "s")
    assert str(TimeSource("column", "t", "ms", 1.0)) == "column 't' (ms, inferred from its median step 1)"


def test_time_source_choices_come_from_the_reader(logs):
    with pytest.raises(UnitError, match="applies to MCAP and ROS bags.*is CSV"):
        read_channels(logs["csv"], time_source="log")
    with pytest.raises(UnitError, match="choose header, log or publish"):
        read_channels(logs["mcap"], time_source="bogus")


def test_the_listing_and_the_reading_go_through_the_same_reader(logs):
    for key in ("csv", "ros2", "dir"):
        listing = list_log(logs[key])
        chans = read_channels(logs[key]).channels
        listed = {t.topic for t in listing}
        for c in chans.values():  # every channel read comes from a topic (or column) the listing shows
            assert c.source in listed or c.source.split(".")[0] in listed, (key, c.source, listed)
    assert np.array_equal(read_channels(logs["ros2"]).channels["gyro"].values,
                          read_channels(logs["dir"]).channels["gyro"].values)
