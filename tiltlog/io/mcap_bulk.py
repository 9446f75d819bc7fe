"""Writing an MCAP file of many small messages in bulk (a 1 h, 1 kHz log is 3.3 million messages).

``mcap.writer.Writer.add_message`` costs ~12 µs a message in Python (a record object, a
chunk builder and a message index entry each), which makes an hour of ``simulate`` a matter
of minutes. Here the messages arrive as arrays, in log-time order, and each chunk's records
and message indexes are assembled as whole byte strings (the index entries with numpy); the
rest of the file -- header, schemas, channels, chunk records, chunk indexes, statistics,
summary offsets, footer -- is written with ``mcap.records`` as ``Writer`` writes it: the same
layout (schemas and channels in the first chunk, zstd chunks of ``chunk_bytes`` uncompressed,
message indexes after each chunk, the summary with its CRC). ``tests/test_io_mcap_bulk.py``
reads the result with ``mcap``'s own readers (indexed and streamed).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from typing import BinaryIO

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import MCAP0_MAGIC

__all__ = ["write_messages"]

_MESSAGE = struct.Struct("<BQHIQQ")  # opcode, record length, channel id, sequence, log time, publish time
_MESSAGE_INDEX = struct.Struct("<BQHI")  # opcode, record length, channel id, byte length of the entries


def write_messages(f: BinaryIO, schemas: Sequence[tuple[str, str, bytes]],
                   channels: Sequence[tuple[str, str, int]], channel: np.ndarray, log_time_ns: np.ndarray,
                   data: Sequence[bytes], *, chunk_bytes: int, profile: str = "", library: str = "tiltlog") -> None:
    """Write a whole MCAP file: its schemas, channels and messages.

    Parameters
    ----------
    f : binary file
        Written from its current position (the caller makes it atomic).
    schemas : sequence of (name, encoding, data)
        Schema ids are 1, 2, ... in this order.
    channels : sequence of (topic, message_encoding, schema_id)
        Channel ids are 1, 2, ... in this order.
    channel : numpy.ndarray of int, shape (N,)
        Each message's index into ``channels`` (0-based).
    log_time_ns : numpy.ndarray of int, shape (N,)
        Each message's log time (also its publish time), non-decreasing.
    data : sequence of bytes, length N
        Each message's payload.
    chunk_bytes : int
        A chunk is closed once its uncompressed records exceed this (as ``Writer(chunk_size=)``).
    """
    channel = np.asarray(channel, dtype=np.int64)
    times = np.asarray(log_time_ns, dtype=np.int64)
    n = times.size
    if channel.shape != (n,) or len(data) != n:
        raise ValueError("channel, log_time_ns and data must have one entry per message")
    if n and (np.diff(times) < 0).any():
        raise ValueError("messages must be in log-time order")
    ends = np.cumsum(np.fromiter(map(len, data), dtype=np.int64, count=n) + _MESSAGE.size)  # of each record

    out = RecordBuilder()
    f.write(MCAP0_MAGIC)
    Header(profile, library).write(out)
    f.write(out.end())
    schema_recs = [Schema(id=i + 1, name=nm, encoding=enc, data=d) for i, (nm, enc, d) in enumerate(schemas)]
    channel_recs = [Channel(id=i + 1, topic=tp, message_encoding=enc, schema_id=sid, metadata={})
                    for i, (tp, enc, sid) in enumerate(channels)]
    for r in schema_recs + channel_recs:
        r.write(out)
    prefix = out.end()  # the first chunk opens with the schemas and channels, as Writer's does
    chunk_indexes: list[ChunkIndex] = []
    compressor = zstandard.ZstdCompressor()
    start = 0
    while start < n:
        base = int(ends[start - 1]) if start else 0
        # the first message after which the chunk holds more than chunk_bytes closes it
        stop = int(np.searchsorted(ends, base + chunk_bytes - len(prefix), side="right")) + 1
        stop = min(stop, n)
        body = prefix + _records(channel[start:stop], times[start:stop], data[start:stop])
        offsets = len(prefix) + np.concatenate(([0], ends[start:stop - 1] - base))
        chunk_indexes.append(_write_chunk(f, out, body, channel[start:stop], times[start:stop], offsets,
                                          compressor))
        prefix, start = b"", stop
    if n == 0 and prefix:
        f.write(prefix)
    DataEnd(0).write(out)
    f.write(out.end())

    summary_start = f.tell()
    summary = RecordBuilder()
    groups: list[SummaryOffset] = []

    def group(opcode: int, recs) -> None:
        first = summary.count
        for r in recs:
            r.write(summary)
        groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + first,
                                    group_length=summary.count - first))

    counts = np.bincount(channel, minlength=len(channels)).tolist()
    stats = Statistics(attachment_count=0, channel_count=len(channels),
                       channel_message_counts={i + 1: c for i, c in enumerate(counts) if c},
                       chunk_count=len(chunk_indexes), message_count=n, metadata_count=0,
                       message_start_time=int(times[0]) if n else 0, message_end_time=int(times[-1]) if n else 0,
                       schema_count=len(schemas))
    group(Opcode.SCHEMA, schema_recs)
    group(Opcode.CHANNEL, channel_recs)
    group(Opcode.STATISTICS, [stats])
    group(Opcode.CHUNK_INDEX, chunk_indexes)
    group(Opcode.ATTACHMENT_INDEX, [])  # empty, as Writer's
    group(Opcode.METADATA_INDEX, [])
    offset_start = summary_start + summary.count
    for g in groups:
        g.write(summary)
    body = summary.end()
    crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, offset_start), zlib.crc32(body))
    f.write(body)
    Footer(summary_start=summary_start, summary_offset_start=offset_start, summary_crc=crc).write(out)
    f.write(out.end())
    f.write(MCAP0_MAGIC)


def _records(channel: np.ndarray, times: np.ndarray, data: Sequence[bytes]) -> bytes:
    """One chunk's message records, joined (built chunk by chunk: never a second copy of every message)."""
    pack = _MESSAGE.pack
    return b"".join([pack(5, 22 + len(d), c, 0, t, t) + d  # 5: Opcode.MESSAGE
                     for c, t, d in zip((channel + 1).tolist(), times.tolist(), data)])


def _write_chunk(f: BinaryIO, out: RecordBuilder, body: bytes, channel: np.ndarray, times: np.ndarray,
                 offsets: np.ndarray, compressor: zstandard.ZstdCompressor) -> ChunkIndex:
    """One chunk record and its message indexes (one per channel present); returns its index."""
    packed = compressor.compress(body)
    chunk = Chunk(compression="zstd", data=packed, message_start_time=int(times.min()),
                  message_end_time=int(times.max()), uncompressed_crc=zlib.crc32(body),
                  uncompressed_size=len(body))
    chunk_start = f.tell()
    chunk.write(out)
    rec = out.end()
    f.write(rec)
    index_start = f.tell()
    index_offsets: dict[int, int] = {}
    parts = []
    pos = 0
    present, first = np.unique(channel, return_index=True)
    for c in present[np.argsort(first)].tolist():  # in the order the channels first appear, as Writer's
        sel = channel == c
        entries = np.empty((int(sel.sum()), 2), dtype="<u8")
        entries[:, 0], entries[:, 1] = times[sel], offsets[sel]
        raw = entries.tobytes()
        index_offsets[c + 1] = index_start + pos
        parts.append(_MESSAGE_INDEX.pack(Opcode.MESSAGE_INDEX, 2 + 4 + len(raw), c + 1, len(raw)) + raw)
        pos += len(parts[-1])
    f.write(b"".join(parts))
    return ChunkIndex(message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
                      chunk_start_offset=chunk_start, chunk_length=len(rec), message_index_offsets=index_offsets,
                      message_index_length=pos, compression="zstd", compressed_size=len(packed),
                      uncompressed_size=len(body))
