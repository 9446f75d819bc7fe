"""JSON MCAP topics read in bulk (io/json_columns.py): the same numbers as one json.loads per message."""

import json

import numpy as np
import pytest
from mcap.writer import Writer

import tiltlog.io.mcap as mcap_reader
from tiltlog.io.json_columns import numeric_leaves, read_columns
from tiltlog.io.mcap import read_mcap_channels
from tiltlog.io.spec import parse_spec
from tiltlog.io.writers import write_channels
from tiltlog.log import RawChannel


def _columns(texts, first=None):
    """read_columns over messages laid out in one buffer with gaps between them (as in a chunk)."""
    blobs = [t.encode() if isinstance(t, str) else t for t in texts]
    buf, starts = b"", []
    for b in blobs:
        buf += b"\xff" * 31
        starts.append(len(buf))
        buf += b
    u8 = np.frombuffer(buf, dtype=np.uint8)
    return read_columns(u8, np.array(starts), np.array([len(b) for b in blobs]), json.loads(blobs[0]) if first is None else first)


def test_numeric_leaves_in_document_order():
    obj = {"header": {"stamp": {"sec": 1, "nanosec": 2}, "frame_id": "x9"}, "ok": True, "v": [1.5, {"a": -2}],
           "none": None}
    assert numeric_leaves(obj) == [("header", "stamp", "sec"), ("header", "stamp", "nanosec"), ("v", 0), ("v", 1, "a")]


@pytest.mark.parametrize("values", [
    [0.1, -2.5e-300, 1e22, 123456789.12345678, -0.0, 5e-324, 1.7976931348623157e308],
    list(np.random.default_rng(0).normal(0, 30, 500)),
])
def test_numbers_are_what_json_loads_and_float_give(values):
    texts = [json.dumps({"header": {"stamp": {"sec": i, "nanosec": 7 * i}, "frame_id": "imu 1.5e3"},
                         "flag": True, "value": v, "n": -i}) for i, v in enumerate(values)]
    cols = _columns(texts)
    assert cols is not None and [c.dtype for c in cols] == [np.int64, np.int64, np.float64, np.int64]
    np.testing.assert_array_equal(cols[2], np.array([json.loads(t)["value"] for t in texts]))
    assert np.signbit(cols[2]).tolist() == np.signbit(np.array(values)).tolist()
    np.testing.assert_array_equal(cols[0], np.arange(len(values)))
    np.testing.assert_array_equal(cols[3], -np.arange(len(values)))


def test_integers_stay_exact_and_overflow_falls_back():
    big = 2**62 + 1
    assert _columns([f'{{"t": {big}}}', f'{{"t": {big + 2}}}'])[0].tolist() == [big, big + 2]
    assert _columns(['{"t": 1}', f'{{"t": {2**64}}}']) is None


@pytest.mark.parametrize("other", [
    '{"value": 2.0, "extra": 1}',      # another shape
    '{"valuf": 2.0}',                  # another key
    '{"value": NaN}',                  # json.dumps' non-finite
    '{"value": "2.0"}',                # a string
    '{"value": .5}',                   # not JSON
    '{"value": 05}',                   # a leading zero
    '{"value": 1-2}',                  # not a number
    '{"value": 2.0}{"value": 3.0}',    # two objects in one message
    '{"va\\"lue": 2.0}',               # an escaped quote
])
def test_anything_irregular_is_left_to_the_generic_decoder(other):
    assert _columns(['{"value": 1.0}', other, '{"value": 3.0}']) is None


def test_a_different_first_message_and_whitespace():
    assert _columns(['{"value": 1}', '{"value": 2}'])[0].dtype == np.int64
    assert _columns(['{"value": 1}', '{"value": 2.5}']) is None  # an integer column meets a float
    assert _columns(['{"value":1.5}', '{"value": 2.5}']) is None  # the skeletons differ
    assert _columns(['{"value": 1.5e3}', '{"value": 25}'])[0].tolist() == [1500.0, 25.0]


def _foxglove_log(path, n=3000, bad_at=None):
    """A Foxglove-style JSON MCAP: /imu with a header stamp and a vector, /tilt with a plain value."""
    rng = np.random.default_rng(3)
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        s = w.register_schema("Imu", "jsonschema", b"{}")
        imu = w.register_channel("/imu", "json", s)
        tilt = w.register_channel("/tilt", "json", s)
        for i in range(n):
            t_ns = 1_700_000_000_000_000_000 + i * 1_000_000 + int(rng.integers(0, 1000))
            v = float(rng.normal(0, 20))
            msg = {"header": {"stamp": {"sec": t_ns // 10**9, "nanosec": t_ns % 10**9}, "frame_id": "imu"},
                   "angular_velocity": {"x": 0.0, "y": v, "z": -v}, "ok": True}
            if i == bad_at:
                msg["angular_velocity"]["y"] = float("nan")
            w.add_message(imu, log_time=t_ns + 5, data=json.dumps(msg).encode(), publish_time=t_ns + 9)
            if i % 13 == 0:
                w.add_message(tilt, log_time=t_ns, data=json.dumps({"value": round(v, 1)}).encode(), publish_time=t_ns)
        w.finish()


@pytest.mark.parametrize("time_source", [None, "log", "publish"])
@pytest.mark.parametrize("bad_at", [None, 1500])
def test_bulk_and_generic_read_the_same_channels(tmp_path, monkeypatch, time_source, bad_at):
    p = tmp_path / "fox.mcap"
    _foxglove_log(p, bad_at=bad_at)
    spec = parse_spec(["gyro=/imu.angular_velocity.y", "tilt=/tilt"])
    bulk = read_mcap_channels(p, spec, time_source)
    monkeypatch.setattr(mcap_reader, "USE_BULK_JSON", False)
    one = read_mcap_channels(p, spec, time_source)
    assert bulk[1:] == one[1:]
    for name, ch in one[0].items():
        np.testing.assert_array_equal(bulk[0][name].t_s, ch.t_s)
        np.testing.assert_array_equal(bulk[0][name].values, ch.values)
        assert bulk[0][name].t0_ns == ch.t0_ns


def test_the_bulk_path_is_taken(tmp_path, monkeypatch):
    t = np.arange(2000) / 500.0
    write_channels(tmp_path / "sim.mcap", {"tilt": RawChannel("tilt", t, np.sin(t)),
                                           "gyro": RawChannel("gyro", t, np.cos(t))}, "mcap")

    def generic(*a, **k):
        raise AssertionError("the generic decoder was used")

    monkeypatch.setattr(mcap_reader, "_extract_generic", generic)
    chans, tsrc, _ = read_mcap_channels(tmp_path / "sim.mcap")
    assert tsrc.kind == "header"
    np.testing.assert_array_equal(chans["gyro"].values, np.cos(t))
