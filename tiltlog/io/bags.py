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
* ROS 1 messages have their own serialization; each message is decoded by rosbags and written again as
  CDR (with the definitions the bag carries), then read the same way (slower: ~0.1 ms a message).
  ``header.stamp`` is the ROS 1 header's stamp; the record time is the log time.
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


def _schema_text(conn, typestore, ros1: bool) -> str:
    """The ROS 2 ``.msg`` definition text (with its dependencies) of a connection's type, as CDR carries it.

    ROS 1's ``time`` / ``duration`` are ``builtin_interfaces`` structs (``int32 sec, uint32 nanosec``) in CDR.
    """
    from rosbags.interfaces import MessageDefinitionFormat

    if not ros1 and conn.msgdef.format == MessageDefinitionFormat.MSG and conn.msgdef.data:
        return conn.msgdef.data
    text = typestore.generate_msgdef(conn.msgtype, ros_version=2)[0]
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


def _topics(reader, ros1: bool, path) -> dict:
    """``{topic: TopicColumns}`` of an open rosbags reader (every message's bytes as CDR, with its record time)."""
    from mcap.records import Schema

    from tiltlog.io.topics import MessageColumns, TopicColumns

    conns = list(reader.connections)
    store = _typestore_for(conns, ros1)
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
        topics[name] = TopicColumns(name, "cdr", Schema(id=i, name=msgtype, encoding="ros2msg", data=text.encode()))
        wanted += group
    payloads: dict[str, list] = {n: [] for n in topics}
    times: dict[str, list] = {n: [] for n in topics}
    try:
        if ros1:  # (rosbags' ros1_to_cdr misreads std_msgs/Header here; through the message object it is right)
            for conn, t_ns, raw in reader.messages(connections=wanted):
                msg = store.deserialize_ros1(raw, conn.msgtype)
                payloads[conn.topic].append(bytes(store.serialize_cdr(msg, conn.msgtype)))
                times[conn.topic].append(t_ns)
        else:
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
