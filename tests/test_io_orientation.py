"""Orientation quaternions: ``.orientation.roll|pitch|yaw`` (PlotJuggler's derived fields) for --map and info --all,
checked against scipy's rotations; a raw quaternion component mapped as an angle is warned about."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cli_run import run
from rosbags_client import recording, write_bag, write_orientation_bag
from tiltlog.io import read_channels
from tiltlog.io.quaternion import euler_from_quaternion
from tiltlog.io.spec import parse_spec


def test_angles_are_scipys_zyx_euler_angles():
    rng = np.random.default_rng(7)
    q = rng.normal(size=(2000, 4)) * rng.uniform(0.2, 3.0, size=(2000, 1))  # not of unit norm
    yaw, pitch, roll = Rotation.from_quat(q).as_euler("ZYX").T  # scalar-last (x, y, z, w), as ROS
    got = {a: euler_from_quaternion(*q.T, a) for a in ("roll", "pitch", "yaw")}
    np.testing.assert_allclose(got["pitch"], pitch, atol=1e-9)
    ok = np.abs(pitch) < np.deg2rad(89.0)  # away from gimbal lock roll and yaw are unique
    np.testing.assert_allclose(got["roll"][ok], roll[ok], atol=1e-9)
    np.testing.assert_allclose(got["yaw"][ok], yaw[ok], atol=1e-9)


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    d = tmp_path_factory.mktemp("orient")
    rec = recording(dur_s=4.0)
    return rec, {"imu": write_bag(d / "imu", "sqlite3", rec), "types": write_orientation_bag(d / "types", rec)}


@pytest.mark.parametrize("source", ["/tilt/quat.quaternion.pitch", "/tilt/pose.pose.orientation.pitch",
                                    "/tilt/q.pitch", "/tilt/quat/quaternion/pitch_deg"])
def test_quaternion_types_give_the_angle_written(bags, source):
    rec, out = bags
    chans, _, warnings = read_channels(out["types"], parse_spec([f"tilt={source}"]))
    t_ns, deg = rec["tilt"]
    np.testing.assert_allclose(chans["tilt"].values, deg, atol=1e-9)
    np.testing.assert_array_equal(chans["tilt"].t0_ns + np.rint(chans["tilt"].t_s * 1e9).astype(np.int64), t_ns)
    assert chans["tilt"].unit == ("deg" if source.endswith("_deg") else "rad")
    assert not any("quaternion component" in w for w in warnings)


def test_imu_orientation_pitch_is_read_vectorised_and_equals_the_tilt(bags):
    rec, out = bags
    chans, _, _ = read_channels(out["imu"], parse_spec(["tilt=/imu/data/orientation/pitch"]))
    tg, _ = rec["gyro"]
    tt, deg = rec["tilt"]
    np.testing.assert_allclose(chans["tilt"].values, np.interp(tg, tt, deg), atol=1e-9)


def test_a_raw_component_as_the_tilt_is_warned_about(bags):
    _, out = bags
    _, _, warnings = read_channels(out["imu"], parse_spec(["tilt=/imu/data.orientation.y"]))
    hit = [w for w in warnings if "quaternion component" in w]
    assert len(hit) == 1 and "--map tilt=/imu/data.orientation.pitch" in hit[0]


def test_info_all_lists_the_derived_angles(bags):
    _, out = bags
    res = run("info", out["types"], "--all", "--map", "tilt=/tilt/q.pitch")
    for path in ("/tilt/quat.quaternion.pitch", "/tilt/pose.pose.orientation.roll", "/tilt/q.yaw",
                 "/imu/data.orientation.pitch"):
        assert path in res.output, path
