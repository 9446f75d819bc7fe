"""Issue 23's small things: the joint that moves is suggested, a field the type has is suggested, info does not
cut a source, a batch's error line names the batch."""

import pytest

from cli_run import run
from rosbags_client import recording, write_bag
from tiltlog.errors import ChannelNotFound
from tiltlog.io import read_channels
from tiltlog.io.spec import parse_spec


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    return write_bag(tmp_path_factory.mktemp("small") / "bag", "mcap", recording(dur_s=3.0))


def test_the_default_joint_warning_suggests_the_joint_that_moves(bag):
    _, _, warnings = read_channels(bag)
    hit = [w for w in warnings if "holds the joints" in w]
    assert len(hit) == 1
    assert "'wheel' is constant, 'pivot' moves" in hit[0] and "--map encoder=/joint_states.position[pivot]" in hit[0]


@pytest.mark.parametrize("channel, example", [("tilt", "/imu/data.orientation.pitch"),
                                              ("gyro", "/joint_states.velocity[wheel]")])
def test_a_topic_without_a_field_suggests_one_its_type_has(bag, channel, example):
    topic = "/imu/data" if channel == "tilt" else "/joint_states"
    with pytest.raises(ChannelNotFound, match=rf"e\.g\. {example.replace('[', '.').replace(']', '.')}"):
        read_channels(bag, parse_spec([f"{channel}={topic}"]))


def test_info_prints_the_whole_source(bag):
    res = run("info", bag, "--map", "encoder=/joint_states.position[pivot]")
    assert "/joint_states.position[pivot] (joint 'pivot')" in res.output


@pytest.mark.slow
def test_a_batch_error_line_names_the_batch_not_its_last_log(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,tilt_deg,gyro_dps\n")
    res = run("report", bad, "sample_logs/swing.csv", "-o", tmp_path / "rep", ok=False)
    last = [line for line in res.stderr.splitlines() if line.startswith("tiltlog: error:")]
    assert res.exit_code == 2 and last == [
        f"tiltlog: error: 1 of 2 logs could not be reported ({bad}); their errors are in report.md"]
