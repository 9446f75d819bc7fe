"""Test bags written by ``rosbags`` (an independent client: the way ``ros2 bag record`` / ``rosbag record`` store
messages), and read back with it.

:func:`write_bag` writes one recording -- ``/imu/data`` (sensor_msgs/Imu: the gyro on angular_velocity.y, and
the tilt as the orientation quaternion about y), ``/joint_states`` (sensor_msgs/JointState, joints
``['wheel', 'pivot']``: the encoder is ``pivot``), ``/tilt/pitch_deg`` (std_msgs/Float64, degrees) -- with
epoch header stamps, in one of :data:`KINDS`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

T0_NS = 1_700_000_000_123_456_789
KINDS = ("mcap", "sqlite3", "sqlite3-msgzstd", "mcap-filezstd", "ros1")


def recording(dur_s: float = 12.0, gyro_hz: float = 250.0, tilt_hz: float = 50.0, enc_hz: float = 125.0, seed: int = 1):
    """``{name: (t_ns int64, values)}``: a swing, angle in deg, rate in deg/s; times from :data:`T0_NS`."""
    rng = np.random.default_rng(seed)

    def times(rate):
        n = int(dur_s * rate)
        return T0_NS + np.rint(np.arange(n) / rate * 1e9).astype(np.int64) + rng.integers(0, 1000, n)

    def angle(t):
        s = (t - T0_NS) / 1e9
        return 20.0 * np.sin(2 * np.pi * 0.7 * s) + 5.0 * np.sin(2 * np.pi * 2.3 * s)

    def rate(t):
        s = (t - T0_NS) / 1e9
        return 20.0 * 2 * np.pi * 0.7 * np.cos(2 * np.pi * 0.7 * s) + 5.0 * 2 * np.pi * 2.3 * np.cos(2 * np.pi * 2.3 * s)

    tg, tt, te = times(gyro_hz), times(tilt_hz), times(enc_hz)
    return {"gyro": (tg, rate(tg) + rng.normal(0, 0.5, tg.size)), "tilt": (tt, angle(tt) + rng.normal(0, 0.2, tt.size)),
            "encoder": (te, angle(te)), "wheel": (te, 0.3 * np.ones(te.size))}


def _store(ros1: bool):
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)


def _messages(rec, ros1: bool):
    """(t_ns, topic, msgtype, message) in time order."""
    ts = _store(ros1)
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Quat, Vec = T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Vector3"]
    Imu, Joint, F64 = T["sensor_msgs/msg/Imu"], T["sensor_msgs/msg/JointState"], T["std_msgs/msg/Float64"]

    def header(ns, frame):
        stamp = Time(sec=int(ns // 10**9), nanosec=int(ns % 10**9))
        return Header(seq=0, stamp=stamp, frame_id=frame) if ros1 else Header(stamp=stamp, frame_id=frame)

    out = []
    tg, g = rec["gyro"]
    tt, a = rec["tilt"]
    # the orientation quaternion at the gyro's stamps: a rotation about y by the tilt (interpolated)
    pitch = np.deg2rad(np.interp(tg, tt, a))
    z9 = np.zeros(9)
    for ns, w, p in zip(tg.tolist(), np.deg2rad(g).tolist(), pitch.tolist()):
        q = Quat(x=0.0, y=float(np.sin(p / 2)), z=0.0, w=float(np.cos(p / 2)))
        out.append((ns, "/imu/data", Imu.__msgtype__, Imu(header=header(ns, "imu"), orientation=q,
                    orientation_covariance=z9, angular_velocity=Vec(x=0.01, y=w, z=-0.02),
                    angular_velocity_covariance=z9, linear_acceleration=Vec(x=0.0, y=0.0, z=9.81),
                    linear_acceleration_covariance=z9)))
    te, e = rec["encoder"]
    wheel = rec["wheel"][1]
    for ns, p, wv in zip(te.tolist(), np.deg2rad(e).tolist(), wheel.tolist()):
        out.append((ns, "/joint_states", Joint.__msgtype__, Joint(header=header(ns, ""), name=["wheel", "pivot"],
                    position=np.array([wv, p]), velocity=np.zeros(2), effort=np.zeros(0))))
    for ns, v in zip(tt.tolist(), a.tolist()):
        out.append((ns, "/tilt/pitch_deg", F64.__msgtype__, F64(data=float(v))))
    out.sort(key=lambda m: m[0])
    return out


def write_bag(path: Path, kind: str, rec=None) -> Path:
    """Write ``rec`` (default :func:`recording`) as ``kind`` at ``path`` (a directory; ROS 1: a ``.bag`` file)."""
    rec = recording() if rec is None else rec
    ros1 = kind == "ros1"
    ts = _store(ros1)
    msgs = _messages(rec, ros1)
    if ros1:
        from rosbags.rosbag1 import Writer

        with Writer(path) as w:
            conns = {}
            for ns, topic, msgtype, m in msgs:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
                w.write(conns[topic], ns, ts.serialize_ros1(m, msgtype))
        return path
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP if kind.startswith("mcap") else StoragePlugin.SQLITE3)
    if kind.endswith("zstd"):
        w.set_compression(CompressionMode.MESSAGE if "msg" in kind else CompressionMode.FILE, CompressionFormat.ZSTD)
    with w:
        conns = {}
        for ns, topic, msgtype, m in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts, offered_qos_profiles=[sensor_qos()])
            w.write(conns[topic], ns, ts.serialize_cdr(m, msgtype))
    return path


def sensor_qos():
    """Best-effort, keep-last 5: a sensor driver's QoS, as ``ros2 bag record`` stores what it offered."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    inf = QosTime(2147483647, 4294967295)
    return Qos(QosHistory.KEEP_LAST, 5, QosReliability.BEST_EFFORT, QosDurability.VOLATILE, inf, inf,
               QosLiveliness.AUTOMATIC, inf, False)


def read_bag(path: Path) -> dict:
    """``{topic: (msgtype, [(t_ns, message), ...])}`` as rosbags reads the bag (rosbag2 or ROS 1)."""
    from rosbags.highlevel import AnyReader

    out: dict = {}
    with AnyReader([Path(path)], default_typestore=_store(False)) as r:
        for conn, t, raw in r.messages():
            out.setdefault(conn.topic, (conn.msgtype, []))[1].append((t, r.deserialize(raw, conn.msgtype)))
    return out


def write_orientation_bag(path: Path, rec=None, storage: str = "sqlite3") -> Path:
    """A rosbag2 with the gyro (Imu) and the tilt as a quaternion about y in three standard types:
    ``/tilt/quat`` geometry_msgs/QuaternionStamped, ``/tilt/pose`` geometry_msgs/PoseStamped,
    ``/tilt/q`` geometry_msgs/Quaternion (no header)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    rec = recording() if rec is None else rec
    ts = _store(False)
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Quat, QS, PS = T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/QuaternionStamped"], T["geometry_msgs/msg/PoseStamped"]
    Pose, Point = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/Point"]
    msgs = [m for m in _messages(rec, False) if m[1] == "/imu/data"]
    tt, a = rec["tilt"]
    for ns, deg in zip(tt.tolist(), a.tolist()):
        h = Header(stamp=Time(sec=int(ns // 10**9), nanosec=int(ns % 10**9)), frame_id="tilt")
        r = np.deg2rad(deg)
        q = Quat(x=0.0, y=float(np.sin(r / 2)), z=0.0, w=float(np.cos(r / 2)))
        msgs += [(ns, "/tilt/quat", QS.__msgtype__, QS(header=h, quaternion=q)),
                 (ns, "/tilt/pose", PS.__msgtype__, PS(header=h, pose=Pose(position=Point(x=0.0, y=0.0, z=0.0),
                                                                             orientation=q))),
                 (ns, "/tilt/q", Quat.__msgtype__, q)]
    msgs.sort(key=lambda m: m[0])
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conns = {}
        for ns, topic, msgtype, m in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], ns, ts.serialize_cdr(m, msgtype))
    return path
