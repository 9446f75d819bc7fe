"""The bulk MCAP writer (io/mcap_bulk.py) writes the file mcap's own Writer writes, byte for byte."""

import io
import json

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from tiltlog.io.mcap_bulk import write_messages
from tiltlog.io.writers import CHUNK_BYTES, JSON_TOPICS, write_channels
from tiltlog.log import RawChannel


def _channels(seed=0, dur_s=20.0):
    rng = np.random.default_rng(seed)
    gyro_t = np.arange(int(dur_s * 1000)) / 1000.0
    tilt_t = np.sort(rng.uniform(0, dur_s, int(dur_s * 75)))  # jittered, some at the gyro's times
    tilt_t[::50] = gyro_t[:: 1000 * 50 // 75][: tilt_t[::50].size]
    tilt_t = np.sort(tilt_t)
    gyro = rng.normal(0.0, 30.0, gyro_t.size)
    gyro[[7, 100, 2000]] = [np.nan, np.inf, -np.inf]  # written as json.dumps writes them
    return {"tilt": RawChannel("tilt", tilt_t, np.round(rng.normal(0, 20, tilt_t.size), 1)),
            "gyro": RawChannel("gyro", gyro_t, gyro),
            "encoder": RawChannel("encoder", gyro_t, np.cumsum(rng.normal(0, 0.1, gyro_t.size)))}


def _with_mcap_writer(channels):
    """What write_channels(..., "mcap") wrote before the bulk writer: one Writer.add_message per sample."""
    from tiltlog.io.writers import _JSON_SCHEMA, _merged, _ordered

    names = _ordered(channels)
    f = io.BytesIO()
    w = Writer(f, chunk_size=CHUNK_BYTES)
    w.start(profile="", library="tiltlog")
    schema = w.register_schema("tiltlog/Sample", "jsonschema", json.dumps(_JSON_SCHEMA).encode())
    ids = [w.register_channel(JSON_TOPICS[c], "json", schema) for c in names]
    for i, t_ns, v in _merged(channels, names):
        sec, nsec = divmod(t_ns, 1_000_000_000)
        data = json.dumps({"stamp": {"sec": sec, "nanosec": nsec}, "value": v}).encode()
        w.add_message(ids[i], log_time=t_ns, data=data, publish_time=t_ns)
    w.finish()
    return f.getvalue()


def test_json_mcap_is_byte_for_byte_what_the_mcap_writer_writes(tmp_path):
    channels = _channels(dur_s=8.0)
    p = tmp_path / "log.mcap"
    write_channels(p, channels, "mcap")
    assert p.read_bytes() == _with_mcap_writer(channels)


def test_the_file_reads_back_indexed_and_streamed(tmp_path):
    channels = _channels(seed=1, dur_s=5.0)
    p = tmp_path / "log.mcap"
    write_channels(p, channels, "mcap")
    with open(p, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        got = {}
        for _, ch, m in reader.iter_messages():
            got.setdefault(ch.topic, []).append((m.log_time, json.loads(m.data)["value"]))
    assert summary.statistics.message_count == sum(c.t_s.size for c in channels.values())
    assert len(summary.chunk_indexes) == summary.statistics.chunk_count > 10
    for name, c in channels.items():
        t, v = zip(*got[JSON_TOPICS[name]])
        np.testing.assert_array_equal(np.array(t), np.rint(c.t_s * 1e9).astype(np.int64))
        np.testing.assert_array_equal(np.array(v), c.values)
    with open(p, "rb") as f:  # every record, CRCs checked
        kinds = [type(r).__name__ for r in StreamReader(f, validate_crcs=True).records]
    assert kinds.count("Message") == summary.statistics.message_count and kinds[-1] == "Footer"


def test_bad_message_arrays_are_refused():
    f = io.BytesIO()
    with pytest.raises(ValueError, match="log-time order"):
        write_messages(f, [("s", "jsonschema", b"{}")], [("/a", "json", 1)], np.zeros(2, int),
                       np.array([2, 1]), [b"{}", b"{}"], chunk_bytes=1024)
    with pytest.raises(ValueError, match="one entry per message"):
        write_messages(f, [("s", "jsonschema", b"{}")], [("/a", "json", 1)], np.zeros(2, int),
                       np.array([1, 2]), [b"{}"], chunk_bytes=1024)
