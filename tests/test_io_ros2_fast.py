"""The vectorised ROS 2 reader against mcap's and mcap_ros2's own, one message at a time.

Oracles: :class:`mcap.stream_reader.StreamReader` (which records a file yields, and
where a damaged one breaks) and :class:`mcap_ros2.decoder.DecoderFactory` (what each
message holds). Payloads are built here by a small CDR writer written from the spec
(alignment relative to the end of the 4-byte header, strings with their NUL), so odd
frame_id lengths, several joint names and big-endian messages are covered.
"""

import struct

import numpy as np
import pytest
from mcap.records import Channel, Chunk, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory

import tiltlog.io.mcap as mcap_reader
import tiltlog.io.mcap_scan as mcap_scan
from test_io_helpers import make_raw
from tiltlog.errors import TiltlogError
from tiltlog.io import cdr, read_channels
from tiltlog.io.ros2_msgs import FLOAT64, IMU, JOINT_STATE
from tiltlog.io.spec import parse_spec
from tiltlog.io.writers import write_channels

FLOAT32 = "float32 data\n"
VECTOR3_STAMPED = """# A 3-vector with a header (comments and blank lines as ros2 bag stores them)

std_msgs/Header header   # stamp and frame
geometry_msgs/Vector3 vector
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
"""
SCHEMAS = {"sensor_msgs/msg/Imu": IMU, "sensor_msgs/msg/JointState": JOINT_STATE,
           "std_msgs/msg/Float64": FLOAT64, "std_msgs/msg/Float32": FLOAT32,
           "geometry_msgs/msg/Vector3Stamped": VECTOR3_STAMPED}


class Cdr:
    """A literal CDR writer: 4-byte header, then primitives aligned to their size from its end."""

    def __init__(self, little: bool = True):
        self.e = "<" if little else ">"
        self.b = bytearray(b"\x00\x01\x00\x00" if little else b"\x00\x00\x00\x00")

    def put(self, fmt: str, *vals):
        size = struct.calcsize(fmt)
        while (len(self.b) - 4) % size:
            self.b.append(0)
        for v in vals:
            self.b += struct.pack(self.e + fmt, v)
        return self

    def string(self, s: bytes, nul: bool = True):
        self.put("I", len(s) + nul)
        self.b += s + b"\x00" * nul
        return self

    def seq(self, fmt: str, vals):
        self.put("I", len(vals))
        if len(vals):
            self.put(fmt, *vals)
        return self

    def header(self, ns: int, frame: bytes):
        self.put("i", ns // 10**9).put("I", ns % 10**9)
        return self.put("I", 0) if frame == b"-" else self.string(frame)


def imu(rng, ns, frame, little=True):
    w = Cdr(little).header(ns, frame).put("d", *rng.normal(size=4)).put("d", *rng.normal(size=9))
    return bytes(w.put("d", *rng.normal(size=3)).put("d", *rng.normal(size=9)).put("d", *rng.normal(size=3))
                 .put("d", *rng.normal(size=9)).b)


def joint_state(rng, ns, frame, names, n_pos, n_vel, n_eff, little=True):
    w = Cdr(little).header(ns, frame).put("I", len(names))
    for name in names:
        w.string(name)
    return bytes(w.seq("d", rng.normal(size=n_pos)).seq("d", rng.normal(size=n_vel)).seq("d", rng.normal(size=n_eff)).b)


def vector3_stamped(rng, ns, frame, little=True):
    return bytes(Cdr(little).header(ns, frame).put("d", *rng.normal(size=3)).b)


def scalar(rng, fmt, little=True):
    return bytes(Cdr(little).put(fmt, rng.normal()).b)


FRAMES = [b"", b"a", b"ab", b"abc", b"base_link", b"imu_link_12", b"x" * 17, b"-"]  # b"-": length 0, no NUL


def payloads(kind: str, n: int = 300, seed: int = 0, big_endian: str = "mixed") -> list[bytes]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        little = {"mixed": bool(rng.integers(2)), "none": True, "all": False}[big_endian]
        ns = 1_700_000_000 * 10**9 + i * 2_000_000 + int(rng.integers(0, 999_999))
        frame = FRAMES[int(rng.integers(len(FRAMES)))]
        if kind == "sensor_msgs/msg/Imu":
            out.append(imu(rng, ns, frame, little))
        elif kind == "sensor_msgs/msg/JointState":
            k = int(rng.integers(1, 4))
            names = [bytes(rng.choice(list(b"abcdefgh"), int(rng.integers(0, 7))).tolist()) for _ in range(k)]
            out.append(joint_state(rng, ns, frame, names, int(rng.integers(1, 4)), int(rng.integers(0, 3)),
                                   int(rng.integers(0, 3)), little))
        elif kind == "geometry_msgs/msg/Vector3Stamped":
            out.append(vector3_stamped(rng, ns, frame, little))
        else:
            out.append(scalar(rng, "d" if kind.endswith("Float64") else "f", little))
    return out


def generic(kind: str, msgs: list[bytes], tokens: list):
    """float(field) per message through mcap_ros2, or None when any message does not give a number."""
    decode = DecoderFactory().decoder_for("cdr", Schema(id=1, name=kind, encoding="ros2msg", data=SCHEMAS[kind].encode()))
    vals, stamps = [], []
    try:
        for m in msgs:
            obj = decode(m)
            vals.append(float(mcap_reader._get(obj, tokens, "")))
            if hasattr(obj, "header"):
                stamps.append(int(obj.header.stamp.sec) * 10**9 + int(obj.header.stamp.nanosec))
    except (TiltlogError, ValueError, TypeError):
        return None
    return np.array(vals), (np.array(stamps, dtype=np.int64) if stamps else None)


def fast(kind: str, msgs: list[bytes], tokens: list, pad: int = 3):
    layout = cdr.compile_layout(kind, SCHEMAS[kind])
    assert layout is not None
    buf = b"".join(b"\xee" * pad + m for m in msgs)  # odd padding: messages at unaligned addresses
    size = np.array([len(m) for m in msgs], dtype=np.int64)
    start = np.cumsum(size + pad) - size
    return cdr.read_fields(layout, np.frombuffer(buf, np.uint8), start, size, tokens, cdr.has_stamp(layout))


PATHS = {
    "sensor_msgs/msg/Imu": ["angular_velocity.y", "angular_velocity.x", "orientation.w", "orientation_covariance[0]",
                            "angular_velocity_covariance[8]", "linear_acceleration.z",
                            "linear_acceleration_covariance[4]", "header.stamp.sec", "header.stamp.nanosec"],
    "sensor_msgs/msg/JointState": ["position[0]", "header.stamp.nanosec"],
    "geometry_msgs/msg/Vector3Stamped": ["vector.x", "vector.z"],
    "std_msgs/msg/Float64": ["data"],
    "std_msgs/msg/Float32": ["data"],
}


@pytest.mark.parametrize("endian", ["none", "all", "mixed"])
@pytest.mark.parametrize("kind", sorted(PATHS))
def test_fields_equal_generic_decode_bit_for_bit(kind, endian):
    msgs = payloads(kind, big_endian=endian, seed=len(kind))
    for path in PATHS[kind]:
        tokens = mcap_reader.parse_source(path)
        want, got = generic(kind, msgs, tokens), fast(kind, msgs, tokens)
        assert want is not None and got is not None, path
        assert want[0].tobytes() == got[0].tobytes(), path
        if want[1] is not None:
            np.testing.assert_array_equal(got[1], want[1])


def test_joint_state_layouts_and_indices():
    rng = np.random.default_rng(5)
    msgs = [joint_state(rng, 10**9 * i + 7, f, names, 3, nv, ne, little)
            for i, (f, names, nv, ne, little) in enumerate([
                (b"a", [b"pendulum"], 0, 0, True), (b"ab", [b"j1", b"j22", b""], 1, 0, True),
                (b"", [], 2, 3, False), (b"base", [b"x" * 13, b"y"], 0, 2, True), (b"-", [b"q"], 3, 0, False)])]
    for path in ["position[0]", "position[1]", "position[2]"]:
        tokens = mcap_reader.parse_source(path)
        want, got = generic("sensor_msgs/msg/JointState", msgs, tokens), fast("sensor_msgs/msg/JointState", msgs, tokens)
        assert got is not None and want[0].tobytes() == got[0].tobytes()
        np.testing.assert_array_equal(got[1], want[1])
    # velocity[0] is past the end of some messages: the generic decoder must report it
    assert fast("sensor_msgs/msg/JointState", msgs, ["velocity", 0]) is None
    assert fast("sensor_msgs/msg/JointState", msgs[3:4], ["effort", 1]) is not None


@pytest.mark.parametrize("path", ["header.frame_id", "name[0]", "position", "orientation", "nope", "data[0]"])
def test_not_a_number_is_left_to_the_generic_decoder(path):
    kind = "sensor_msgs/msg/JointState" if path in ("name[0]", "position") else "sensor_msgs/msg/Imu"
    assert fast(kind, payloads(kind, 20), mcap_reader.parse_source(path)) is None


def test_irregular_messages_fall_back():
    rng = np.random.default_rng(9)
    good = [imu(rng, 10**9 + i, b"base_link") for i in range(10)]
    tokens = ["angular_velocity", "y"]
    assert fast("sensor_msgs/msg/Imu", good, tokens) is not None
    assert fast("sensor_msgs/msg/Imu", good[:5] + [good[5][:-1]] + good[6:], tokens) is None  # one byte short
    assert fast("sensor_msgs/msg/Imu", good[:5] + [imu(rng, 1, "bäse".encode())] + good[6:], tokens) is None
    assert fast("sensor_msgs/msg/Imu", good[:5] + [b"\x00\x01\x00"] + good[6:], tokens) is None  # no CDR header
    huge = bytearray(good[0])
    huge[12:16] = struct.pack("<I", 1 << 31)  # frame_id length far past the end
    assert fast("sensor_msgs/msg/Imu", [bytes(huge)] + good, tokens) is None
    assert cdr.compile_layout("sensor_msgs/msg/Imu", "std_msgs/Header header\nwstring w\n") is None
    assert cdr.compile_layout("my_msgs/msg/Thing", FLOAT64) is None


# -- whole files: the reader with and without the vectorised path ------------------------------------------------


def read_both(path, spec=None, time_source=None):
    out = []
    for use_fast in (True, False):
        mcap_reader.USE_FAST_CDR = use_fast
        try:
            chans, tsrc, warns = read_channels(path, spec, time_source=time_source)
            out.append(({k: (c.t_s.tobytes(), c.values.tobytes(), c.source, c.unit) for k, c in chans.items()},
                        tsrc, warns))
        except TiltlogError as exc:
            out.append((type(exc).__name__, str(exc)))
        finally:
            mcap_reader.USE_FAST_CDR = True
    return out


@pytest.fixture(scope="module")
def ros2_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("fast") / "r.mcap"
    write_channels(p, make_raw(seed=11, dur_s=3.0, jitter_ns=30_000, t0_ns=1_700_000_000_123_456_789), "ros2")
    return p


@pytest.mark.parametrize("time_source", [None, "header", "log", "publish"])
@pytest.mark.parametrize("maps", [[], ["gyro=/imu/data.angular_velocity.x", "encoder=/joint_states.position[0]"],
                                  ["gyro=/imu/data.orientation_covariance[0]", "truth=/imu/data.header.stamp.nanosec"],
                                  ["encoder=/joint_states.position[1]"], ["gyro=/imu/data.header.frame_id"],
                                  ["encoder=/joint_states.velocity[0]"], ["gyro=/imu/data"]])
def test_our_writer_files_read_the_same(ros2_file, time_source, maps):
    with_fast, generic_only = read_both(ros2_file, parse_spec(maps), time_source)
    assert with_fast == generic_only


def no_generic(topic, *args, **kwargs):
    raise AssertionError(f"generic decoder used for {topic.topic}")


def test_our_writer_files_take_the_fast_path(ros2_file, monkeypatch):
    monkeypatch.setattr(mcap_reader, "_extract_generic", no_generic)
    chans, tsrc, _ = read_channels(ros2_file)
    assert set(chans) == {"tilt", "gyro", "encoder", "truth"} and ("header", ("gyro", "encoder")) in tsrc.by_kind


def write_payloads(path, topics: dict, chunk_size=4096, compression=CompressionType.NONE):
    """A ROS 2 MCAP of hand-built payloads: topic -> (schema name, [payload], [log time ns])."""
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=chunk_size, compression=compression)
        w.start(profile="ros2")
        for topic, (kind, msgs, times) in topics.items():
            sid = w.register_schema(kind, "ros2msg", SCHEMAS[kind].encode())
            cid = w.register_channel(topic, "cdr", sid)
            for m, t in zip(msgs, times):
                w.add_message(cid, log_time=t, data=m, publish_time=t + 1000)
        w.finish()


@pytest.fixture(scope="module")
def hand_built(tmp_path_factory):
    d = tmp_path_factory.mktemp("hand")
    n = 400
    times = (1_000_000_000 + np.arange(n) * 2_000_000).tolist()
    topics = {"/imu/data": ("sensor_msgs/msg/Imu", payloads("sensor_msgs/msg/Imu", n, 1), times),
              "/joint_states": ("sensor_msgs/msg/JointState", payloads("sensor_msgs/msg/JointState", n, 2), times),
              "/tilt": ("std_msgs/msg/Float32", payloads("std_msgs/msg/Float32", n // 7, 3), times[::7][: n // 7]),
              "/truth/vec": ("geometry_msgs/msg/Vector3Stamped", payloads("geometry_msgs/msg/Vector3Stamped", n, 4),
                             times)}
    write_payloads(d / "h.mcap", topics)
    write_payloads(d / "hz.mcap", topics, compression=CompressionType.ZSTD)
    return d / "h.mcap", d / "hz.mcap"


@pytest.mark.parametrize("maps", [["truth=/truth/vec.vector.y"], ["encoder=/joint_states.position[0]"],
                                  ["encoder=/joint_states.position[2]"], ["gyro=/imu/data.linear_acceleration.x"]])
@pytest.mark.parametrize("time_source", [None, "log", "publish"])
def test_hand_built_files_read_the_same(hand_built, maps, time_source):
    for p in hand_built:
        with_fast, generic_only = read_both(p, parse_spec(maps), time_source)
        assert with_fast == generic_only


def test_hand_built_files_take_the_fast_path(hand_built, monkeypatch):
    monkeypatch.setattr(mcap_reader, "_extract_generic", no_generic)
    for p in hand_built:
        chans, tsrc, _ = read_channels(p, parse_spec(["truth=/truth/vec.vector.y"]))
        assert set(chans) == {"tilt", "gyro", "encoder", "truth"} and str(tsrc) == "log (tilt); header (gyro, encoder, truth)"


def old_scan(path):
    """What the reader must keep: mcap's stream reader, record by record, where a chunk that cannot be read
    (``breakup_chunk`` with its CRC checked raises) is skipped and the reading goes on (issue 27); the first
    broken record outside a chunk ends it. Returns the messages kept, the reason it ended early, the chunks skipped."""
    known, kept, reason, skipped = {}, [], "the file ends before its footer", 0
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, emit_chunks=True, record_size_limit=1 << 30).records:
                if isinstance(rec, Chunk):
                    try:
                        inner = breakup_chunk(rec, validate_crc=True)
                    except Exception:
                        skipped += 1
                        continue
                else:
                    inner = [rec]
                for r in inner:
                    if isinstance(r, Channel):
                        known.setdefault(r.id, r.topic)
                    elif isinstance(r, Message) and r.channel_id in known:
                        kept.append((known[r.channel_id], r.log_time, r.publish_time, r.data))
                    elif isinstance(r, Footer):
                        reason = None
        except Exception as exc:
            reason = f"a broken record near byte {f.tell()} ({f'{type(exc).__name__} {exc}'.strip()})"
    return kept, reason, skipped


def index_ends(data: bytes) -> list[int]:
    """Byte offsets just inside top-level message index records (where a cut tests their reading)."""
    out, pos = [], 8
    while pos + 9 <= len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 0x07:
            out += [pos + 9 + k for k in (0, 3, 6, 14, 22, 30) if k < length]
        if op in (0x02, 0x0F):  # footer / data end: the rest is the summary
            break
        pos += 9 + length
    return out


@pytest.mark.parametrize("which", [0, 1])
def test_scan_keeps_what_the_stream_reader_yields(hand_built, tmp_path, which):
    data = hand_built[which].read_bytes()
    rng = np.random.default_rng(which)
    p = tmp_path / "damaged.mcap"
    cuts = rng.integers(100, len(data), 12).tolist() + index_ends(data)[:24]
    cases = [data] + [data[:int(c)] for c in cuts]
    for _ in range(12):
        d = bytearray(data)
        i = int(rng.integers(0, len(d) - 8))
        d[i:i + 8] = rng.integers(0, 256, 8, dtype=np.uint8).tobytes()
        cases.append(bytes(d))
    for case in cases:
        p.write_bytes(case)
        want, reason, skipped = old_scan(p)
        try:
            topics, damage, count = mcap_scan._scan(p)
        except TiltlogError:
            assert not want
            continue
        got = sorted((name, lt, pt, t.messages.data(i)) for name, t in topics.items()
                     for i, (lt, pt) in enumerate(zip(t.messages.log_time.tolist(), t.messages.publish_time.tolist())))
        assert count == len(want) and got == sorted(want)
        assert (damage.truncated if damage else None) == reason
        assert len(damage.lost if damage else ()) == skipped
