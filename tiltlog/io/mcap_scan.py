"""Reading an MCAP file as a stream into per-topic message columns (the scan behind :mod:`tiltlog.io.mcap`).

The file is never read via its index, so a file truncated by a crash is read up to the first
broken record. Chunks are split here (one loop over record headers) and message fields read with
numpy; message-index records are skipped (read and checked as mcap's ``MessageIndex.read`` would, by
:class:`tiltlog.io.mcap_private.SkippingStreamReader`, the one place private APIs are used);
a malformed chunk goes through mcap's own ``breakup_chunk``, so what is recovered and the reason
given stay mcap's.

A chunk that cannot be read -- it does not decompress, its CRC does not match what it decompresses
to (a flipped bit that zstd or an uncompressed chunk would pass on silently), its records do not
parse -- is skipped and recorded (:class:`LostChunk`: where it is and the log-time span it held), and
the records after it are read: one bad chunk costs its own messages, not the rest of the file. A
broken record *framing* (a length that runs off the file) still ends the readable part.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from io import BytesIO

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Message, Schema
from mcap.stream_reader import breakup_chunk

from tiltlog.errors import LogFormatError
from tiltlog.io import cdr
from tiltlog.io.mcap_private import stream_reader
from tiltlog.io.topics import MessageColumns, TopicColumns

__all__ = ["MCAP_MAGIC", "LostChunk", "Damage", "chunk_record_size", "scan_files"]

MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True)
class LostChunk:
    """A chunk skipped because it cannot be read.

    Attributes
    ----------
    file : str
        The file it is in.
    offset : int
        Its record's first byte in the file.
    start_ns, end_ns : int
        The log times of its first and last message, as its header states them (ns).
    reason : str
        Why it cannot be read (the decompressor's or mcap's words, or the CRC mismatch).
    """

    file: str
    offset: int
    start_ns: int
    end_ns: int
    reason: str


@dataclass(frozen=True)
class Damage:
    """What a scan could not read: the reason the readable part ended early (or None), and the chunks skipped."""

    truncated: str | None = None
    lost: tuple[LostChunk, ...] = field(default_factory=tuple)


class _Corrupt(Exception):
    """A chunk whose content cannot be trusted (it does not decompress, or its CRC does not match)."""


_REC = struct.Struct("<BQ")
_MSG_HEAD = struct.Struct("<BQHIQQ")  # opcode, length, channel id, sequence, log time, publish time
_OP_MESSAGE, _OP_SCHEMA, _OP_CHANNEL = int(Opcode.MESSAGE), int(Opcode.SCHEMA), int(Opcode.CHANNEL)


def _decompress(chunk: Chunk) -> bytes:
    """A chunk's records, as :func:`mcap.stream_reader.breakup_chunk` reads them, checked against its CRC.

    Raises
    ------
    _Corrupt
        It does not decompress, or its CRC (when written: non-zero) does not match.
    """
    try:
        if chunk.compression == "zstd":
            import zstandard
            data = zstandard.decompress(chunk.data, chunk.uncompressed_size)
        elif chunk.compression == "lz4":
            import lz4.frame
            data = lz4.frame.decompress(chunk.data)
        else:
            data = chunk.data
    except Exception as exc:  # zstandard.ZstdError, lz4's RuntimeError, a size it cannot allocate
        raise _Corrupt(f"{chunk.compression} cannot decompress it: {type(exc).__name__} {exc}".strip()) from None
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise _Corrupt("its CRC does not match its content")
    return data


def _split_chunk(chunk: Chunk):
    """(bytes, message record offsets, [(offset, Schema or Channel)]) of a well-formed chunk, else None.

    Well-formed: every record lies inside the chunk, a message record is at least 22
    bytes, a schema or channel record parses to exactly its length. A chunk that is not
    is left to :func:`~mcap.stream_reader.breakup_chunk`, whose reading (or error) counts.
    A chunk whose content cannot be trusted raises :class:`_Corrupt`.
    """
    data = _decompress(chunk)
    try:
        n, pos = len(data), 0
        msgs, other = [], []
        unpack = _REC.unpack_from
        while pos < n:
            if pos + 9 > n:
                return None
            op, length = unpack(data, pos)
            end = pos + 9 + length
            if end > n:
                return None
            if op == _OP_MESSAGE:
                if length < 22:
                    return None
                msgs.append(pos)
            elif op == _OP_SCHEMA or op == _OP_CHANNEL:
                stream = ReadDataStream(BytesIO(data[pos + 9:end]))
                rec = (Schema if op == _OP_SCHEMA else Channel).read(stream)
                if stream.count != length:
                    return None
                other.append((pos, rec))
            pos = end
        return data, msgs, other
    except Exception:
        return None


class _Collector:
    """Schemas, channels and the bytes of every message record, in stream order.

    A message counts when its channel record came before it: channels remember the
    position (in the joined buffer) where they became known.
    """

    def __init__(self):
        self.schemas: dict[int, Schema] = {}
        self.by_id: dict[int, TopicColumns] = {}
        self.known: dict[int, int] = {}
        self.pieces: list[bytes] = []
        self.positions: list[np.ndarray] = []
        self.size = 0

    def _meta(self, rec, where: int) -> None:
        if isinstance(rec, Schema):
            self.schemas[rec.id] = rec
        elif isinstance(rec, Channel) and rec.id not in self.by_id:
            self.by_id[rec.id] = TopicColumns(rec.topic, rec.message_encoding, self.schemas.get(rec.schema_id))
            self.known[rec.id] = where

    def _piece(self, data: bytes, positions) -> None:
        self.positions.append(np.asarray(positions, dtype=np.int64) + self.size)
        self.pieces.append(data)
        self.size += len(data)

    def records(self, records) -> None:
        for rec in records:
            if isinstance(rec, Message):
                head = _MSG_HEAD.pack(Opcode.MESSAGE, 22 + len(rec.data), rec.channel_id, rec.sequence,
                                      rec.log_time, rec.publish_time)
                self._piece(head + rec.data, [0])
            else:
                self._meta(rec, self.size)

    def chunk(self, data: bytes, msgs: list[int], other: list) -> None:
        for pos, rec in other:
            self._meta(rec, self.size + pos)
        self._piece(data, msgs)

    def finish(self) -> tuple[dict[str, TopicColumns], int]:
        buf = b"".join(self.pieces)
        self.pieces = []
        u8 = np.frombuffer(buf, dtype=np.uint8)
        pos = np.concatenate(self.positions) if self.positions else np.zeros(0, dtype=np.int64)

        def col(at: int, code: str) -> np.ndarray:
            return cdr.read_at(u8, pos + at, code)

        cid = col(9, "u2")
        known = np.full(1 << 16, np.iinfo(np.int64).max, dtype=np.int64)
        for i, where in self.known.items():
            known[i] = where
        keep = known[cid] <= pos
        count = int(keep.sum())
        length, log_time, publish_time = col(1, "u8").astype(np.int64), col(15, "u8"), col(23, "u8")
        for i, topic in self.by_id.items():
            sel = np.flatnonzero(keep & (cid == i))
            topic.messages = MessageColumns(buf, u8, pos[sel] + 31, length[sel] - 22, log_time[sel], publish_time[sel])
        return {t.topic: t for t in self.by_id.values()}, count


def chunk_record_size(chunk: Chunk) -> int:
    """The size of a chunk's whole record (opcode, length and fields), to find its first byte."""
    return 9 + 8 + 8 + 8 + 4 + 4 + len(chunk.compression.encode()) + 8 + len(chunk.data)


def _scan(path) -> tuple[dict[str, TopicColumns], Damage | None, int]:
    """Read every record as a stream. Returns topics, what could not be read (or None), #messages.

    Chunks are split here (one pass over record headers, message fields then read
    with numpy); a chunk that is not well formed goes through mcap's own
    ``breakup_chunk``, so what is read from a damaged file, and the reason given, are
    mcap's. A chunk that cannot be read is skipped (:class:`LostChunk`) and the scan goes on.
    """
    col = _Collector()
    reason = "the file ends before its footer"
    lost: list[LostChunk] = []
    with open(path, "rb") as f:
        reader = stream_reader(f, emit_chunks=True, record_size_limit=1 << 30)
        try:
            for rec in reader.records:
                if isinstance(rec, Chunk):
                    got: list = []               # the records mcap reads before a malformed one count
                    try:
                        split = _split_chunk(rec)
                        if split is None:
                            got.extend(breakup_chunk(rec))
                        else:
                            col.chunk(*split)
                    except Exception as exc:  # _Corrupt, or mcap's error on records that do not parse
                        why = str(exc) if isinstance(exc, _Corrupt) else f"{type(exc).__name__} {exc}".strip()
                        times = [r.log_time for r in got if isinstance(r, Message)]
                        lost.append(LostChunk(str(path), f.tell() - chunk_record_size(rec),
                                              int(max(times, default=rec.message_start_time)),
                                              int(rec.message_end_time), why))
                    col.records(got)
                elif isinstance(rec, (Message, Schema, Channel)):
                    col.records([rec])
                elif isinstance(rec, Footer):
                    reason = None
        except Exception as exc:  # any broken record ends the readable part
            if not col.by_id and f.tell() <= len(MCAP_MAGIC) + 64 and "magic" in str(exc).lower():
                raise LogFormatError(f"{path}: not an MCAP file (bad magic)") from None
            reason = f"{type(exc).__name__} {exc}".strip()
            reason = f"a broken record near byte {f.tell()} ({reason})"
    topics, count = col.finish()
    damage = Damage(reason, tuple(lost)) if reason is not None or lost else None
    return topics, damage, count


def _scan_files(paths) -> tuple[dict[str, TopicColumns], Damage | None, int]:
    """:func:`_scan` over several files read as one recording (a split rosbag2), in the order given.

    Topics are matched by name (their schema must agree); each file's buffer is joined once and the
    message offsets shifted, so the result looks like one scan. A truncated file is named in the reason;
    the chunks lost in each file are all listed.
    """
    paths = list(paths)
    if len(paths) == 1:
        return _scan(paths[0])
    scans = [(p, *_scan(p)) for p in paths]
    reasons = [f"{getattr(p, 'name', p)}: {d.truncated}" for p, _, d, _ in scans if d is not None and d.truncated]
    lost = tuple(c for _, _, d, _ in scans if d is not None for c in d.lost)
    bufs, offsets, size = [], [], 0
    for _, topics, _, _ in scans:
        buf = next((t.messages.buf for t in topics.values() if t.messages is not None), b"")
        bufs.append(buf)
        offsets.append(size)
        size += len(buf)
    joined = b"".join(bufs)
    u8 = np.frombuffer(joined, dtype=np.uint8)
    parts: dict[str, list] = {}
    first: dict[str, TopicColumns] = {}
    for (p, topics, _, _), off in zip(scans, offsets):
        for name, t in topics.items():
            if name in first and t.schema_name != first[name].schema_name:
                raise LogFormatError(f"{p}: topic {name} is {t.schema_name or 'schemaless'} here but "
                                     f"{first[name].schema_name or 'schemaless'} in an earlier file of the bag")
            first.setdefault(name, t)
            m = t.messages
            parts.setdefault(name, []).append((m.start + off, m.size, m.log_time, m.publish_time))
    for name, t in first.items():
        cols = list(zip(*parts[name]))
        t.messages = MessageColumns(joined, u8, *(np.concatenate(c) for c in cols))
    damage = Damage("; ".join(reasons) or None, lost) if reasons or lost else None
    return first, damage, sum(c for _, _, _, c in scans)


#: The public name of :func:`_scan_files` (topics, damage or None, message count).
scan_files = _scan_files
