"""ROS bags through ``rosbags``: rosbag2 sqlite3 (``.db3``), compressed and split rosbag2, ROS 1 ``.bag``.

``rosbags`` (pure Python, maintained) is the container layer: it opens the bag (a rosbag2 directory
with its ``metadata.yaml``, a lone ``.db3`` file, a ROS 1 bag), decompresses what is compressed
(``compression_mode: file`` -- ``NAME_0.db3.zstd`` / ``NAME_0.mcap.zstd`` -- or ``message``), and gives
each message's raw bytes with its record time. Those bytes are put into
:class:`~tiltlog.io.topics.TopicColumns` and read by :func:`tiltlog.io.mcap.read_topic_channels`,
exactly as an MCAP file's are, so discovery, ``--map`` paths, units, joints and the vectorised
decoding of the hot ROS 2 types (:mod:`tiltlog.io.cdr`) are the same for every container.

* ROS 2 messages are CDR already; the message definition is the bag's own where it stores one
  (rosbag2 from Iron on, MCAP storage), else the standard one of that type from rosbags' type store
  (Humble and earlier sqlite3 bags store none).
* ROS 1 messages have their own serialization (packed, no alignment, no encapsulation header): the hot
  types are read vectorised from the raw bytes (:mod:`tiltlog.io.cdr` with ``packed=True``); anything else
  is decoded by rosbags and written again as CDR for the generic decoder (``TopicColumns.to_cdr``; rosbags'
  own ``ros1_to_cdr`` misreads ``std_msgs/Header`` in 0.11). ROS 1 ``time`` is ``builtin_interfaces/Time``.
  ``header.stamp`` is the ROS 1 header's stamp; the record time is the log time.
* Uncompressed sqlite3 storage: rosbags opens and checks the bag; the message rows are then fetched
  column-wise from rosbag2's documented tables (:func:`_sqlite_columns`, the file opened immutable),
  not one generator step per message -- an hour of 1 kHz messages reads within 2x of the same bag in MCAP
  (``benchmarks/bench_bags.py``).
* A bag record has one time, the time it was received: ``--time-source log`` and ``publish`` both
  give it; the default is ``header.stamp`` where the message has one.
* A lone ``.mcap.zstd`` (a file-compressed MCAP outside its directory) is decompressed into a temporary
  file and read as an MCAP.
"""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

import numpy as np

from tiltlog.errors import LogFormatError, TiltlogError
from tiltlog.io.reader import CONVERTER_HINT, Channels, check_time_source

__all__ = ["Rosbag2Reader", "Rosbag1Reader", "ZstdMcapReader", "SQLITE_MAGIC", "ROSBAG1_MAGIC", "ZSTD_MAGIC"]

SQLITE_MAGIC = b"SQLite format 3\x00"
ROSBAG1_MAGIC = b"#ROSBAG V2.0\n"
ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
TIME_SOURCES = (None, "header", "log", "publish")


def _head(path: Path, n: int) -> bytes:
    with open(path, "rb") as f:
        return f.read(n)


def _rosbags_error(path, exc: Exception) -> LogFormatError:
    return LogFormatError(f"{path}: not readable as a ROS bag ({type(exc).__name__}: {exc}); {CONVERTER_HINT}")


_ROS1_TIMES = {"time": "builtin_interfaces/Time", "duration": "builtin_interfaces/Duration"}


def _schema_text(conn, store: "_LazyStore", ros1: bool) -> str:
    """The ROS 2 ``.msg`` definition text (with its dependencies) of a connection's type, as CDR carries it.

    ROS 1's ``time`` / ``duration`` are ``builtin_interfaces`` structs (``int32 sec, uint32 nanosec``) in CDR.
    """
    from rosbags.interfaces import MessageDefinitionFormat

    if not ros1 and conn.msgdef.format == MessageDefinitionFormat.MSG and conn.msgdef.data:
        return conn.msgdef.data
    text = store.get().generate_msgdef(conn.msgtype, ros_version=2)[0]
    if ros1:
        used = set()

        def swap(m):
            used.add(m.group(2))
            return f"{m.group(1)}{_ROS1_TIMES[m.group(2)]}{m.group(3)}"

        text = re.sub(r"^(\s*)(time|duration)(\[\d*\])?(?=\s)", swap, text, flags=re.M)
        for t in sorted(used):
            text += f"{'=' * 80}\nMSG: {_ROS1_TIMES[t]}\nint32 sec\nuint32 nanosec\n"
    return text


def _typestore_for(connections, ros1: bool):
    """rosbags' standard type store, plus every type the bag defines itself (ROS 1 bags always do)."""
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.LATEST)
    types: dict = {}
    for conn in connections:
        if conn.msgdef.format == MessageDefinitionFormat.MSG and conn.msgdef.data:
            try:
                types.update(get_types_from_msg(conn.msgdef.data, conn.msgtype))
            except Exception:  # a definition rosbags cannot parse: its standard type may still do
                continue
    if types:
        try:
            store.register(types)
        except Exception:  # a bag's definition that differs from the store's: keep the store's
            pass
    return store


class _LazyStore:
    """rosbags' type store, built when first needed (building one defines ~200 classes: ~0.5 s)."""

    def __init__(self, connections, ros1: bool):
        self.connections, self.ros1, self.store = connections, ros1, None

    def get(self):
        if self.store is None:
            self.store = _typestore_for(self.connections, self.ros1)
        return self.store


def _sqlite_files(path: Path) -> list[Path] | None:
    """The ``.db3`` files whose messages can be read straight from their tables (uncompressed sqlite3), or None."""
    from tiltlog.io.rosbag2 import _listed, bag_storage

    if path.is_file():
        return [path]
    storage, mode = bag_storage(path)
    if storage != "sqlite3" or mode is not None:
        return None
    listed = _listed((path / "metadata.yaml").read_text(encoding="utf-8", errors="replace"))[0]
    files = [path / Path(f).name for f in listed]
    return files if files and all(f.is_file() for f in files) else None


def _connect(path: Path):
    """``path`` opened read-only and ``immutable`` (no lock taken, no journal written), with apsw (the SQLite
    binding rosbags uses: it builds rows ~1.5x faster than the standard library's)."""
    from urllib.parse import quote

    import apsw

    return apsw.Connection(f"file:{quote(str(path.resolve()))}?immutable=1",
                           flags=apsw.SQLITE_OPEN_READONLY | apsw.SQLITE_OPEN_URI)


def _sqlite_columns(files: list[Path], names) -> dict:
    """``{topic: MessageColumns}`` of the topics ``names``, from rosbag2's sqlite3 tables read in bulk.

    rosbag2's sqlite3 schema (``topics(id, name, ...)``, ``messages(id, topic_id, timestamp, data)``) is
    read with apsw, each file opened ``immutable`` (read-only: no lock, no journal written), in one scan;
    the rows are split by topic with numpy, every topic's messages staying in the one joined buffer.
    """
    from tiltlog.io.topics import MessageColumns

    pieces = []
    for f in files:
        db = _connect(f)
        try:
            ids = {name: i for i, name in db.execute("SELECT id, name FROM topics") if name in names}
            if not ids:
                continue
            rows = list(db.execute(f"SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN "
                                   f"({','.join('?' * len(ids))})", tuple(ids.values())))  # (rowid order)
        finally:
            db.close()
        if rows:
            tid, stamp, data = zip(*rows)
            del rows
            by_id = {i: name for name, i in ids.items()}
            pieces.append((np.asarray(tid, dtype=np.int64), np.asarray(stamp, dtype=np.int64), data, by_id))
    sizes = [np.fromiter(map(len, d), dtype=np.int64, count=len(d)) for _, _, d, _ in pieces]
    buf = b"".join(x for _, _, d, _ in pieces for x in d)
    u8 = np.frombuffer(buf, dtype=np.uint8)
    size = np.concatenate(sizes) if sizes else np.zeros(0, dtype=np.int64)
    start = np.concatenate(([0], np.cumsum(size)[:-1])).astype(np.int64) if size.size else size
    code = {name: k for k, name in enumerate(names)}  # topic ids differ between the files of a split bag
    tid = np.concatenate([_recode(t, {i: code[n] for i, n in by_id.items()}) for t, _, _, by_id in pieces]) \
        if pieces else np.zeros(0, dtype=np.int64)
    stamp = np.concatenate([s for _, s, _, _ in pieces]) if pieces else np.zeros(0, dtype=np.int64)
    out = {}
    for name in names:
        sel = np.flatnonzero(tid == code[name])
        t = stamp[sel].astype(np.uint64)
        out[name] = MessageColumns(buf, u8, start[sel], size[sel], t, t)
    return out


def _recode(ids: np.ndarray, mapping: dict[int, int]) -> np.ndarray:
    out = np.full(ids.shape, -1, dtype=np.int64)
    for old, new in mapping.items():
        out[ids == old] = new
    return out


def _sqlite_topics(files: list[Path], path: Path) -> dict:
    """``{topic: TopicColumns}`` of an uncompressed sqlite3 bag, from its own tables (see :func:`_sqlite_columns`).

    rosbags' reader would first count every topic's messages and find the first and last time (two
    scans of the whole table) before reading one; here the ``topics`` table gives the topics, the
    ``message_definitions`` table (rosbag2 from Iron on) their definitions -- else rosbags' standard
    ones -- and one scan the messages.
    """
    import apsw
    from mcap.records import Schema

    from tiltlog.io.topics import TopicColumns

    types: dict[str, tuple[str, str]] = {}
    defs: dict[str, str] = {}
    for f in files:
        try:
            db = _connect(f)
            try:
                for name, msgtype, fmt in db.execute("SELECT name, type, serialization_format FROM topics"):
                    if name in types and types[name][0] != msgtype:
                        raise LogFormatError(f"{path}: topic {name} is {msgtype} in {f.name} but {types[name][0]} "
                                             "in an earlier file of the bag")
                    types.setdefault(name, (msgtype, fmt))
                tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
                if "message_definitions" in tables:
                    for msgtype, enc, text in db.execute(
                            "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"):
                        if enc == "ros2msg" and text:
                            defs.setdefault(msgtype, text)
            finally:
                db.close()
        except apsw.Error as exc:
            raise LogFormatError(f"{f}: not a readable rosbag2 sqlite3 file ({exc}); {CONVERTER_HINT}") from None
    store = None
    topics: dict[str, TopicColumns] = {}
    for i, (name, (msgtype, fmt)) in enumerate(sorted(types.items()), start=1):
        text = defs.get(msgtype)
        if text is None and fmt == "cdr":
            try:
                if store is None:
                    from rosbags.typesys import Stores, get_typestore

                    store = get_typestore(Stores.LATEST)
                text = store.generate_msgdef(msgtype, ros_version=2)[0]
            except Exception:  # a type nobody defines: listed, not decodable
                text = None
        if fmt != "cdr" or text is None:
            topics[name] = TopicColumns(name, fmt if fmt != "cdr" else "unknown",
                                        Schema(id=i, name=msgtype, encoding="", data=b""))
        else:
            topics[name] = TopicColumns(name, "cdr", Schema(id=i, name=msgtype, encoding="ros2msg", data=text.encode()))
    names = [n for n, t in topics.items() if t.message_encoding == "cdr"]
    columns = _sqlite_columns(files, names)
    empty = np.zeros(0, dtype=np.int64)
    from tiltlog.io.topics import MessageColumns

    for name, t in topics.items():
        t.messages = columns.get(name) or MessageColumns(b"", np.zeros(0, np.uint8), empty, empty,
                                                         empty.astype(np.uint64), empty.astype(np.uint64))
    return topics


def _topics(reader, ros1: bool, path: Path) -> dict:
    """``{topic: TopicColumns}`` of an open rosbags reader (every message's bytes as CDR, with its record time)."""
    from mcap.records import Schema

    from tiltlog.io.topics import MessageColumns, TopicColumns

    conns = list(reader.connections)
    store = _LazyStore(conns, ros1)
    by_topic: dict[str, list] = {}
    for c in conns:
        by_topic.setdefault(c.topic, []).append(c)
    topics: dict[str, TopicColumns] = {}
    wanted = []
    for i, (name, group) in enumerate(sorted(by_topic.items()), start=1):
        msgtype = group[0].msgtype
        if any(c.msgtype != msgtype for c in group[1:]):
            raise LogFormatError(f"{path}: topic {name} has messages of several types "
                                 f"({', '.join(sorted({c.msgtype for c in group}))})")
        try:
            text = _schema_text(group[0], store, ros1)
        except Exception:  # a type nobody defines: listed, not decodable
            topics[name] = TopicColumns(name, "unknown", Schema(id=i, name=msgtype, encoding="", data=b""))
            continue
        schema = Schema(id=i, name=msgtype, encoding="ros2msg", data=text.encode())
        if ros1:
            st = store.get()

            def to_cdr(raw, msgtype=msgtype, st=st):
                return bytes(st.serialize_cdr(st.deserialize_ros1(raw, msgtype), msgtype))

            topics[name] = TopicColumns(name, "ros1", schema, to_cdr=to_cdr)
        else:
            topics[name] = TopicColumns(name, "cdr", schema)
        wanted += group
    payloads: dict[str, list] = {n: [] for n in topics}
    times: dict = {n: [] for n in topics}
    try:
        for conn, t_ns, raw in reader.messages(connections=wanted):
            payloads[conn.topic].append(raw)
            times[conn.topic].append(t_ns)
    except LogFormatError:
        raise
    except Exception as exc:
        raise _rosbags_error(path, exc) from None
    for name, t in topics.items():
        t.messages = MessageColumns.from_payloads(payloads.pop(name), np.asarray(times.pop(name), dtype=np.uint64))
    return topics


class _RosbagsReader:
    """What the rosbag2 and ROS 1 readers share: open with rosbags, read the topics, hand them on."""

    name = ""
    title = ""
    time_sources = TIME_SOURCES
    ros1 = False

    def _open(self, path: Path):
        raise NotImplementedError

    def read_topics(self, path: Path) -> dict:
        try:
            reader = self._open(path)
            reader.open()
        except LogFormatError:
            raise
        except Exception as exc:
            raise _rosbags_error(path, exc) from None
        try:
            return _topics(reader, self.ros1, path)
        finally:
            reader.close()

    def read(self, path: Path, spec, time_source) -> Channels:
        from tiltlog.io.mcap import read_topic_channels

        check_time_source(self, path, time_source)
        topics = self.read_topics(path)
        chans, tsrc, warnings = read_topic_channels(path, topics, spec, time_source)
        return Channels(chans, tsrc, warnings)

    def listing(self, path: Path, spec):
        from tiltlog.io.inventory import topic_listing

        return topic_listing(self.read_topics(path))


class Rosbag2Reader(_RosbagsReader):
    """A rosbag2 directory in sqlite3 storage, or compressed (file or message), or a lone ``.db3`` file."""

    name = "rosbag2"
    title = "rosbag2 directory in sqlite3 storage (.db3), or compressed (zstd, file or message mode); a lone .db3"

    def sniff(self, path: Path) -> bool:
        from tiltlog.io.rosbag2 import bag_storage

        if path.is_dir():
            storage, _ = bag_storage(path)
            return storage in ("sqlite3", "mcap") or (storage is None and any(path.glob("*.db3")))
        return _head(path, len(SQLITE_MAGIC)) == SQLITE_MAGIC

    def files(self, path: Path) -> list[Path]:
        from tiltlog.io.rosbag2 import bag_dir_files

        return bag_dir_files(path) if path.is_dir() else [path]

    def read_topics(self, path: Path) -> dict:
        files = _sqlite_files(path)
        if files is not None:  # uncompressed sqlite3: its tables read in bulk
            return _sqlite_topics(files, path)
        return super().read_topics(path)

    def _open(self, path: Path):
        from rosbags.rosbag2 import Reader

        if path.is_dir() and not (path / "metadata.yaml").is_file():
            dbs = sorted(path.glob("*.db3"))
            if len(dbs) != 1:
                raise LogFormatError(f"{path}: {len(dbs)} .db3 files and no metadata.yaml; read one file at a "
                                     "time, or recreate the metadata with `ros2 bag reindex`")
            path = dbs[0]
        return Reader(path)


class Rosbag1Reader(_RosbagsReader):
    """A ROS 1 bag (``.bag``, format 2.0, compressed chunks included)."""

    name = "rosbag1"
    title = "ROS 1 bag (.bag, bz2 / lz4 chunks)"
    ros1 = True

    def sniff(self, path: Path) -> bool:
        return path.is_file() and _head(path, len(ROSBAG1_MAGIC)) == ROSBAG1_MAGIC

    def files(self, path: Path) -> list[Path]:
        return [path]

    def _open(self, path: Path):
        from rosbags.rosbag1 import Reader

        return Reader(path)


class ZstdMcapReader:
    """A lone zstd-compressed MCAP (``NAME_0.mcap.zstd``, a file of a file-compressed rosbag2)."""

    name = "mcap.zstd"
    title = "zstd-compressed MCAP file (.mcap.zstd)"
    time_sources = TIME_SOURCES

    def sniff(self, path: Path) -> bool:
        return path.is_file() and _head(path, 4) == ZSTD_MAGIC

    def files(self, path: Path) -> list[Path]:
        return [path]

    def _with_plain(self, path: Path, use):
        """``use(plain)`` on the decompressed MCAP in a temporary directory; messages name ``path``, not it."""
        import zstandard

        from tiltlog.io.mcap import is_mcap
        from tiltlog.io.mcap_scan import MCAP_MAGIC

        with tempfile.TemporaryDirectory(prefix="tiltlog-") as tmp:
            plain = Path(tmp) / path.name.removesuffix(".zstd")
            try:
                with open(path, "rb") as src, open(plain, "wb") as dst:
                    zstandard.ZstdDecompressor().copy_stream(src, dst)
            except zstandard.ZstdError as exc:
                raise LogFormatError(f"{path}: zstd data that does not decompress ({exc})") from None
            if not is_mcap(plain):
                what = "an SQLite database" if _head(plain, 16) == SQLITE_MAGIC else "not an MCAP"
                raise LogFormatError(f"{path}: zstd-compressed, but {what} inside (MCAP starts with "
                                     f"{MCAP_MAGIC!r}); read the bag's directory instead, or {CONVERTER_HINT}")
            try:
                return use(plain), str(plain)
            except TiltlogError as exc:
                raise type(exc)(str(exc).replace(str(plain), str(path))) from None

    def read(self, path: Path, spec, time_source) -> Channels:
        from tiltlog.io.mcap import read_mcap_channels

        check_time_source(self, path, time_source)
        (chans, tsrc, warnings), plain = self._with_plain(path, lambda p: read_mcap_channels(p, spec, time_source))
        return Channels(chans, tsrc, [w.replace(plain, str(path)) for w in warnings])

    def listing(self, path: Path, spec):
        from tiltlog.io.inventory import topic_listing
        from tiltlog.io.mcap_scan import scan_files

        return self._with_plain(path, lambda p: topic_listing(scan_files([p])[0]))[0]
