"""Issue 27 item 5: a corrupt MCAP chunk costs its own messages, not the rest of the file -- on reading
(a warning naming the time span lost) and for ``fuse --append`` (the rest copied, saying what is not)."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from cli_run import run
from tiltlog.io import load_log

COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    d = tmp_path_factory.mktemp("recovery")
    run("simulate", "swing", "--duration-s", "12", "--seed", "6", "--ros2", "-o", d / "s.mcap")
    return d / "s.mcap"


def rechunk(src, dst, n_chunks: int, compression: str) -> list[tuple[int, int]]:
    """``src`` written again in about ``n_chunks`` chunks; the (offset, length) of each chunk record."""
    with open(src, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        msgs = list(reader.iter_messages(log_time_order=True))
    total = sum(len(m.data) + 31 for _, _, m in msgs)
    with open(dst, "wb") as out:
        w = Writer(out, chunk_size=total // n_chunks + 1, compression=COMPRESSIONS[compression])
        w.start(header.profile, header.library)
        schemas, chans = {}, {}
        for s, c, m in msgs:
            if s.id not in schemas:
                schemas[s.id] = w.register_schema(s.name, s.encoding, s.data)
            if c.id not in chans:
                chans[c.id] = w.register_channel(c.topic, c.message_encoding, schemas[s.id], c.metadata)
            w.add_message(chans[c.id], m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()
    data = dst.read_bytes()
    chunks, pos = [], 8
    while pos + 9 <= len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            chunks.append((pos, length))
        if op == 0x02:
            break
        pos += 9 + length
    return chunks


def flip(path, at: int) -> None:
    b = bytearray(path.read_bytes())
    b[at] ^= 0x10
    path.write_bytes(bytes(b))


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
@pytest.mark.parametrize("where", [0.1, 0.5, 0.95])
def test_one_flipped_bit_in_chunk_4_of_8_loses_that_chunk_only(source, tmp_path, compression, where):
    clean = tmp_path / "clean.mcap"
    chunks = rechunk(source, clean, 8, compression)
    assert len(chunks) >= 8
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(clean.read_bytes())
    pos, length = chunks[3]
    flip(bad, pos + 9 + int(length * where))   # inside the chunk record's fields and data, not its framing
    a, b = load_log(clean), load_log(bad)
    assert b.duration_s == pytest.approx(a.duration_s, abs=0.05) and a.duration_s == pytest.approx(12.0, abs=0.05)
    said = [w for w in b.warnings if "corrupt" in w]
    assert len(said) == 1 and f"the chunk at byte {pos} is corrupt" in said[0] and "the rest was read" in said[0]
    lo, hi = (float(x) for x in said[0].split("messages from ")[1].split(" are lost")[0].replace(" s", "").split(" to "))
    assert 0.5 < hi - lo < 3.0 and 1.0 < lo < 11.0
    keep = (a.t_s < lo - 0.1) | (a.t_s > hi + 0.1)   # outside the span lost the samples are the clean file's
    np.testing.assert_array_equal(b.gyro_dps[keep], a.gyro_dps[keep])
    assert not any("corrupt" in w for w in a.warnings)


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_append_copies_what_reads_and_says_what_it_left_out(source, tmp_path, compression):
    bad = tmp_path / "bad.mcap"
    chunks = rechunk(source, bad, 8, compression)
    pos, length = chunks[3]
    flip(bad, pos + 9 + length // 2)
    before = bad.read_bytes()
    out = tmp_path / "out.mcap"
    res = run("fuse", bad, "--method", "cf", "--delay", "30", "--ros2", "--append", "-o", out)  # ros2 profile
    copy = [ln for ln in res.stderr.splitlines() if "not in the copy" in ln]
    assert len(copy) == 1 and f"the chunk at byte {pos}, corrupt" in copy[0] and "the rest is copied" in copy[0]
    assert "()" not in res.stderr and bad.read_bytes() == before
    with open(out, "rb") as f:
        topics = {c.topic for _, c, _ in make_reader(f, validate_crcs=True).iter_messages()}
    assert "/tiltlog/cf/joint_state" in topics and len(topics) >= 4
    log = load_log(out)
    assert log.duration_s == pytest.approx(12.0, abs=0.05) and not any("corrupt" in w for w in log.warnings)


def test_append_on_a_cut_file_copies_as_far_as_it_goes(source, tmp_path):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(source.read_bytes()[: int(source.stat().st_size * 0.7)])
    out = tmp_path / "out.mcap"
    res = run("fuse", cut, "--method", "cf", "--delay", "30", "--ros2", "--append", "-o", out)
    said = [ln for ln in res.stderr.splitlines() if "not in the copy" in ln]
    assert len(said) == 1 and "where the file breaks off" in said[0] and "()" not in said[0]
    assert 5.0 < load_log(out).duration_s < 12.0


def test_an_error_reason_is_never_empty():
    from mcap.exceptions import EndOfFile

    from tiltlog.io.estimates import _why

    assert _why(EndOfFile()) == "the file ends early" and _why(ValueError()) == "ValueError"
    assert _why(ValueError("bad")) == "ValueError: bad"
