"""Estimates appended to a rosbag2 the way rosbag2 itself writes a bag: a new bag directory, its metadata true.

:func:`append_to_bag_dir` writes a **new** rosbag2 directory (the source directory is only read):
every message of the source (its bytes and record times, its topics' types, definitions,
serialization format and ``offered_qos_profiles``), the estimate topics merged in by time, in the
source's storage (sqlite3 or MCAP) and compression, through ``rosbags``' writer -- which writes
``metadata.yaml`` with every topic, its count, the start time and duration, and stores each message
type's definition once (a type the source has is reused). The directory appears whole or not at all
(written beside it under a temporary name, then renamed).

:func:`updated_bag_metadata` keeps the ``rosbag2`` metadata record of a copied single MCAP file true
(topics and counts with the estimate topics added).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from io import StringIO
from pathlib import Path
from typing import Sequence

from tiltlog.errors import LogFormatError, TiltlogError
from tiltlog.io.reader import CONVERTER_HINT

__all__ = ["append_to_bag_dir", "updated_bag_metadata", "estimate_qos", "OFFERED_QOS"]

#: The QoS profile every added ROS 2 channel offers (reliable, volatile, as ``ros2 bag record`` stores one).
OFFERED_QOS = """- history: 3
  depth: 0
  reliability: 1
  durability: 2
  deadline:
    sec: 9223372036
    nsec: 854775807
  lifespan:
    sec: 9223372036
    nsec: 854775807
  liveliness: 1
  liveliness_lease_duration:
    sec: 9223372036
    nsec: 854775807
  avoid_ros_namespace_conventions: false"""


def estimate_qos():
    """The QoS the added topics offer (reliable, volatile, keep-last 0: what ``ros2 bag record`` stores)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    never = QosTime(9223372036, 854775807)
    return [Qos(QosHistory.UNKNOWN, 0, QosReliability.RELIABLE, QosDurability.VOLATILE, never, never,
                QosLiveliness.AUTOMATIC, never, False)]


def _store_with(connections):
    """rosbags' latest ROS 2 type store, plus every type the bag defines (for the hash of a type it lacks)."""
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.LATEST)
    for c in connections:
        if c.msgdef.format == MessageDefinitionFormat.MSG and c.msgdef.data and c.msgtype not in store.fielddefs:
            try:
                store.register(get_types_from_msg(c.msgdef.data, c.msgtype))
            except Exception:
                pass
    return store


def append_to_bag_dir(source: str | os.PathLike, out: str | os.PathLike,
                      chans: Sequence[tuple[str, str, str, list]]) -> None:
    """Write a new rosbag2 directory ``out``: ``source``'s messages plus ``chans``, merged by time.

    Parameters
    ----------
    source : path
        A rosbag2 directory (sqlite3 or MCAP storage, compressed or not). Never written to.
    out : path
        The new bag directory; must not exist.
    chans : sequence of (topic, encoding, msgtype, [(t_ns, cdr_bytes), ...])
        The estimate topics (ROS 2 CDR only: a rosbag2 holds nothing else).

    Raises
    ------
    TiltlogError
        ``out`` exists, a topic is in the source already, a non-CDR estimate, a bag rosbags cannot read.
    """
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, Reader, StoragePlugin, Writer

    src, dst = Path(source), Path(out)
    if dst.exists():
        raise TiltlogError(f"{dst}: exists; --append on a bag directory writes a new bag directory")
    if any(enc != "cdr" for _, enc, _, _ in chans):
        raise TiltlogError(f"{src}: a rosbag2 holds ROS 2 (CDR) messages only; append the estimate with --ros2")
    tmp = Path(tempfile.mkdtemp(prefix=f".{dst.name}.", dir=dst.parent))
    try:
        try:
            reader = Reader(src)
            reader.open()
        except Exception as exc:
            raise LogFormatError(f"{src}: not readable as a rosbag2 ({type(exc).__name__}: {exc}); {CONVERTER_HINT}"
                                 ) from None
        try:
            conns = reader.connections
            taken = {c.topic for c in conns} & {topic for topic, _, _, _ in chans}
            if taken:
                raise TiltlogError(f"{src}: already has topic {', '.join(sorted(taken))}; "
                                   "write the estimate to a new bag")
            storage = reader.storage.storages[0].__class__.__name__.lower() if reader.storage.storages else ""
            plugin = StoragePlugin.SQLITE3 if "sqlite" in storage else StoragePlugin.MCAP
            writer = Writer(tmp / dst.name, version=9, storage_plugin=plugin)
            if reader.compression_mode:
                writer.set_compression(CompressionMode[reader.compression_mode.upper()], CompressionFormat.ZSTD)
            store = _store_with(conns)
            with writer:
                mapped = {}
                for c in conns:
                    defined = c.msgdef.format != MessageDefinitionFormat.NONE and c.msgdef.data
                    kw = (dict(msgdef=c.msgdef.data, rihs01=c.digest) if defined and c.digest
                          else dict(typestore=store))
                    mapped[c.id] = writer.add_connection(
                        c.topic, c.msgtype, serialization_format=c.ext.serialization_format,
                        offered_qos_profiles=c.ext.offered_qos_profiles, **kw)
                est = []
                for topic, _, msgtype, msgs in chans:
                    conn = writer.add_connection(topic, msgtype, typestore=store, offered_qos_profiles=estimate_qos())
                    est += [(t, i, conn, data) for i, (t, data) in enumerate(msgs)]
                est.sort(key=lambda m: (m[0], m[1]))
                k = 0
                for c, t_ns, raw in reader.messages():
                    while k < len(est) and est[k][0] <= t_ns:
                        writer.write(est[k][2], est[k][0], est[k][3])
                        k += 1
                    writer.write(mapped[c.id], t_ns, raw)
                for t_ns, _, conn, data in est[k:]:
                    writer.write(conn, t_ns, data)
        except TiltlogError:
            raise
        except Exception as exc:
            raise LogFormatError(f"{src}: cannot copy this bag to append the estimate ({type(exc).__name__}: "
                                 f"{exc})") from None
        finally:
            reader.close()
        os.rename(tmp / dst.name, dst)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def updated_bag_metadata(text: str, added: Sequence[tuple[str, str, int, list]]) -> str:
    """A ``rosbag2`` metadata record's YAML with ``added`` topics (topic, msgtype, count, times ns) in it.

    Its ``message_count``, ``topics_with_message_count``, ``starting_time`` and ``duration`` (and those of a
    single ``files`` entry) then describe the copy. Text that is not such YAML is returned as it is.
    """
    from ruamel.yaml import YAML

    yaml = YAML(typ="safe")
    try:
        doc = yaml.load(text)
        info = doc.get("rosbag2_bagfile_information", doc)  # the MCAP record holds the inner mapping
        topics = info.setdefault("topics_with_message_count", [])
        listed = [t["topic_metadata"].get("offered_qos_profiles") for t in topics]
        qos = yaml.load(OFFERED_QOS) if any(isinstance(q, list) for q in listed) else OFFERED_QOS
        n_new = sum(n for _, _, n, _ in added)
        times = [t for _, _, _, ts in added for t in ts[:1] + ts[-1:]]
        for topic, msgtype, n, _ in added:
            topics.append({"topic_metadata": {"name": topic, "type": msgtype, "serialization_format": "cdr",
                                              "offered_qos_profiles": qos, "type_description_hash": ""},
                           "message_count": n})
        info["message_count"] = int(info.get("message_count", 0)) + n_new

        def widen(entry):
            start = int(entry["starting_time"]["nanoseconds_since_epoch"])
            end = start + int(entry["duration"]["nanoseconds"])
            if times:
                start, end = min(start, min(times)), max(end, max(times))
            entry["starting_time"]["nanoseconds_since_epoch"] = start
            entry["duration"]["nanoseconds"] = end - start

        widen(info)
        files = info.get("files") or []
        if len(files) == 1:
            files[0]["message_count"] = int(files[0].get("message_count", 0)) + n_new
            widen(files[0])
    except Exception:  # not rosbag2's YAML: left as it was
        return text
    out = StringIO()
    yaml.default_flow_style = False
    yaml.dump(doc, out)
    return out.getvalue()
