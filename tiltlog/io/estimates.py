"""Writing fused estimates back into the user's tools: CSV, MCAP (JSON or ROS 2), or a copy of the source bag.

Every file is on the **source's clock**: an estimate is written at the time of the grid sample it
was computed at, which is a gyro sample's own stamp (``Log.t_ns``, integer ns: an MCAP header
stamp or log time, a CSV time column's value; see :mod:`tiltlog.io.align`), so the estimate
overlays the source topics in Foxglove or PlotJuggler and joins the source's rows.

File conventions
----------------
csv
    The source's time column (its name and unit, e.g. ``time_ms`` in ms; ``time_ns`` for an MCAP
    source; ``time_s`` without one) with the source's own values, exactly: decimal numbers
    written from the integer ns (``9, 19, 29`` from a ``millis()`` column stays ``9, 19, 29``;
    ``1700000000.123456`` stays that, never a float's rounding of it); then every quantity the
    method has: ``theta_deg`` and, where it has them, ``bias_dps`` and ``gyro_corrected_dps``.
mcap (JSON)
    Topic ``/tiltlog/<method>``, message encoding ``json``, schema ``tiltlog/Estimate``
    (``jsonschema`` naming each field, its unit and meaning); each message
    ``{"stamp": {"sec", "nanosec"}, "theta_deg": ..., ...}``; log time = publish time = stamp.
mcap (ROS 2, ``ros2=True``)
    ``/tiltlog/<method>/joint_state``, a ``sensor_msgs/msg/JointState`` with a ``header`` whose stamp is
    the source sample's time, one joint named ``<method>``: ``position`` the angle (rad), ``velocity``
    the corrected gyro rate (rad/s) where the method has it. Besides it, one ``std_msgs/msg/Float64``
    topic per quantity in REP 103 units: ``/tiltlog/<method>/angle`` (rad), ``/tiltlog/<method>/bias``
    (rad/s), ``/tiltlog/<method>/gyro_corrected`` (rad/s) (Float64 has no header: their time is the log
    time). Log time = publish time = the stamp. Every channel carries ``offered_qos_profiles``
    (reliable, volatile: what ``ros2 bag record`` stores), so ``ros2 bag play`` can offer them.
    Why JointState: the tilt is one rig joint's angle, the encoder reference is already a JointState
    joint, and a JointState is the standard stamped message holding an angle and its rate in rad and
    rad/s under a name; PlotJuggler and Foxglove plot ``position[<method>]`` over the encoder's
    ``position[pivot]``. (``geometry_msgs/msg/Vector3Stamped`` would have to give x, y and z meanings.)
append
    A copy of the source MCAP (its header profile, schemas, channels, messages, attachments and
    metadata) with the estimate topics above merged in log-time order. The source is only read.
    A source that its index cannot read through (a corrupt chunk, a truncated file) is copied as a
    stream instead: every chunk that reads is copied, each one that does not is left out and named
    (with the log-time span it held) in the warning :func:`write_estimate_file` returns. A schema the
    estimate needs that the source has (same name and encoding) is written once; a ``ros2``-profile
    source takes ROS 2 estimates only (its profile allows CDR messages only); the ``rosbag2`` metadata
    record is updated with the added topics and counts. A rosbag2 *directory* is appended to by
    :func:`tiltlog.io.bag_append.append_to_bag_dir` (a new directory).
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path
from typing import Mapping

import numpy as np

from tiltlog.errors import LogFormatError, TiltlogError
from tiltlog.io.atomic import atomic_write
from tiltlog.log import TimeSource

__all__ = ["QUANTITIES", "INPUTS", "ROS2_QUANTITIES", "estimate_times_ns", "csv_time_column", "write_estimate_file",
           "estimate_json_schema", "format_times"]

#: Each quantity an estimate can have: (unit, meaning).
QUANTITIES = {
    "theta_deg": ("deg", "estimated tilt angle"),
    "bias_dps": ("deg/s", "estimated gyro bias, eq. 1 sign (gyro = rate + bias)"),
    "gyro_corrected_dps": ("deg/s", "gyro rate after the input corrections (clipped peaks rebuilt, gyro lag)"),
}
#: ROS 2 topic suffix and REP 103 unit of each quantity.
#: The filter's inputs on the base-rate grid (``fuse --inputs``), for replaying ``tiltlog export``'s C.
INPUTS = {
    "gyro_dps": ("deg/s", "gyro rate the filter was given (base-rate grid, before its input corrections)"),
    "tilt_deg": ("deg", "tilt sample the filter was given (held between the sensor's updates)"),
    "tilt_new": ("1", "1 where the tilt sample is fresh, else 0"),
}

ROS2_QUANTITIES = {"theta_deg": ("angle", "rad"), "bias_dps": ("bias", "rad/s"),
                   "gyro_corrected_dps": ("gyro_corrected", "rad/s")}
_NS_PER = {"s": 1_000_000_000, "ms": 1_000_000, "us": 1_000, "ns": 1}
_CDR_LE = b"\x00\x01\x00\x00"  # CDR encapsulation header: little-endian
CHUNK_BYTES = 64 * 1024


def estimate_times_ns(t_s: np.ndarray, t0_ns: int | None) -> np.ndarray:
    """The source-clock time of each grid sample, integer ns (``t0_ns`` None: from 0)."""
    return (0 if t0_ns is None else int(t0_ns)) + np.rint(np.asarray(t_s, dtype=np.float64) * 1e9).astype(np.int64)


def format_times(t_ns: np.ndarray, unit: str) -> list[str]:
    """Integer-ns times as exact decimal text in ``unit`` (s, ms, us or ns), no float in between.

    Whole units are written as integers (``9``); otherwise each value with the fewest decimals
    that hold it exactly (``1700000000.123456``, ``-0.5``).
    """
    per = _NS_PER[unit]
    ns = np.asarray(t_ns, dtype=np.int64)
    if per == 1:
        return [str(x) for x in ns.tolist()]
    whole, rest = np.divmod(np.abs(ns), per)
    if not rest.any():
        return [str(x) for x in (ns // per).tolist()]
    digits = len(str(per)) - 1
    out = []
    for neg, w, r in zip((ns < 0).tolist(), whole.tolist(), rest.tolist()):
        text = f"{w}.{r:0{digits}d}".rstrip("0").rstrip(".") if r else str(w)
        out.append("-" + text if neg else text)
    return out


def csv_time_column(time_source: TimeSource) -> tuple[str, str]:
    """``(name, unit)`` of the time column to write, from ``Log.time_source``.

    A CSV source keeps its column (``time_ms`` in ms -> ``("time_ms", "ms")``); a bag or MCAP source
    (header / log / publish time) gets ``time_ns``; anything else ``time_s``.
    """
    if time_source.kind == "column" and time_source.unit in _NS_PER:
        return time_source.column, time_source.unit
    if time_source.is_clock_ns:
        return "time_ns", "ns"
    return "time_s", "s"


def estimate_json_schema(method: str, names) -> dict:
    """The JSON Schema of one ``/tiltlog/<method>`` message: each field with its unit and meaning."""
    props = {"stamp": {"type": "object", "description": "the source sample's time",
                       "properties": {"sec": {"type": "integer", "unit": "s"},
                                      "nanosec": {"type": "integer", "unit": "ns"}},
                       "required": ["sec", "nanosec"]}}
    for n in names:
        unit, what = QUANTITIES[n] if n in QUANTITIES else INPUTS[n]
        props[n] = {"type": "number", "unit": unit, "description": f"{what} [{unit}] ({method})"}
    return {"title": "tiltlog/Estimate", "type": "object", "properties": props, "required": ["stamp", *names]}


def _check(t_s, quantities: Mapping[str, np.ndarray]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    t = np.asarray(t_s, dtype=np.float64)
    cols = {k: np.asarray(v, dtype=np.float64) for k, v in quantities.items()}
    bad = [k for k in cols if k not in QUANTITIES]
    if bad:
        raise ValueError(f"unknown quantity {bad}; quantities are {list(QUANTITIES)}")
    if "theta_deg" not in cols or any(c.shape != t.shape for c in cols.values()):
        raise ValueError("an estimate needs theta_deg, each quantity of the shape of t_s")
    return t, cols


def _write_csv(path, ns, cols, time_column) -> None:
    name, unit = time_column
    body = [format_times(ns, unit)] + [[str(int(x)) for x in c.tolist()] if k == "tilt_new" else [repr(x) for x in c.tolist()]
                      for k, c in cols.items()]
    with atomic_write(path, "w") as f:
        f.write(",".join([name, *cols]) + "\n")
        f.writelines(",".join(row) + "\n" for row in zip(*body))


def _ros2_defs() -> dict[str, str]:
    from tiltlog.io.ros2_msgs import FLOAT64, JOINT_STATE

    return {"std_msgs/msg/Float64": FLOAT64, "sensor_msgs/msg/JointState": JOINT_STATE}


def _pad(buf: bytearray, align: int) -> None:
    buf.extend(b"\x00" * (-(len(buf) - 4) % align))  # CDR alignment counts from after the 4-byte header


def joint_state_cdr(t_ns: int, name: str, position: float, velocity: float | None) -> bytes:
    """One ``sensor_msgs/msg/JointState`` in little-endian CDR: stamp ``t_ns``, one joint ``name``."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    buf = bytearray(_CDR_LE)
    buf += struct.pack("<iIIB", sec, nsec, 1, 0)           # header.stamp, frame_id "" (length 1: the NUL)
    _pad(buf, 4)
    text = name.encode() + b"\x00"
    buf += struct.pack("<II", 1, len(text)) + text          # name: [name]
    for seq in ([position], [] if velocity is None else [velocity], []):  # position, velocity, effort
        _pad(buf, 4)
        buf += struct.pack("<I", len(seq))
        if seq:
            _pad(buf, 8)
            buf += struct.pack(f"<{len(seq)}d", *seq)
    return bytes(buf)


def _messages(method: str, ns: np.ndarray, cols, ros2: bool):
    """``(topic, encoding, schema name, [(t_ns, bytes)...])`` per estimate channel."""
    out = []
    if ros2:
        theta = np.radians(cols["theta_deg"]).tolist()
        rate = np.radians(cols["gyro_corrected_dps"]).tolist() if "gyro_corrected_dps" in cols else None
        states = [joint_state_cdr(t, method, a, None if rate is None else rate[i])
                  for i, (t, a) in enumerate(zip(ns.tolist(), theta))]
        out.append((f"/tiltlog/{method}/joint_state", "cdr", "sensor_msgs/msg/JointState",
                    list(zip(ns.tolist(), states))))
        for n, c in cols.items():
            suffix, _ = ROS2_QUANTITIES[n]
            si = np.radians(c)
            data = [_CDR_LE + struct.pack("<d", v) for v in si.tolist()]
            out.append((f"/tiltlog/{method}/{suffix}", "cdr", "std_msgs/msg/Float64", list(zip(ns.tolist(), data))))
    else:
        lists = {k: v.tolist() for k, v in cols.items()}
        msgs = []
        for i, t_ns in enumerate(ns.tolist()):
            sec, nsec = divmod(t_ns, 1_000_000_000)
            msg = {"stamp": {"sec": sec, "nanosec": nsec}, **{k: v[i] for k, v in lists.items()}}
            msgs.append((t_ns, json.dumps(msg, allow_nan=True).encode()))
        out.append((f"/tiltlog/{method}", "json", "tiltlog/Estimate", msgs))
    return out


def _register(writer, method, names, chans, known: Mapping[tuple[str, str], int] | None = None) -> list[int]:
    """A schema id per estimate channel: a schema the source has (same name and encoding) is reused."""
    known = {} if known is None else known
    ids = []
    for _, enc, name, _ in chans:
        key = (name, "ros2msg" if enc == "cdr" else "jsonschema")
        if key not in known:
            data = (_ros2_defs()[name].encode() if enc == "cdr"
                    else json.dumps(estimate_json_schema(method, names)).encode())
            known[key] = writer.register_schema(name, key[1], data)
        ids.append(known[key])
    return ids


def _channel_metadata(enc: str) -> dict[str, str]:
    from tiltlog.io.bag_append import OFFERED_QOS

    return {"offered_qos_profiles": OFFERED_QOS} if enc == "cdr" else {}


def _write_mcap(path, method, ns, cols, ros2: bool, append_to) -> list[str]:
    from mcap.writer import Writer

    if ns.size and ns.min() < 0:
        raise ValueError("MCAP times must not be negative")
    chans = _messages(method, ns, cols, ros2)
    if append_to is None:
        with atomic_write(path, "wb") as f:
            w = Writer(f, chunk_size=CHUNK_BYTES)
            w.start(profile="ros2" if ros2 else "", library="tiltlog")
            schemas = _register(w, method, list(cols), chans)
            for (topic, enc, _, msgs), schema in zip(chans, schemas):
                cid = w.register_channel(topic, enc, schema, _channel_metadata(enc))
                for t_ns, data in msgs:
                    w.add_message(cid, log_time=t_ns, data=data, publish_time=t_ns)
            w.finish()
        return []
    try:
        with atomic_write(path, "wb") as f:
            w = Writer(f, chunk_size=CHUNK_BYTES)
            with open(append_to, "rb") as src:
                _copy_with(w, _indexed(src), method, list(cols), chans, ros2, append_to)
            w.finish()
        return []
    except _Unindexed:                   # a corrupt chunk or a cut file: copy what reads, as a stream
        pass
    lost: list = []
    with atomic_write(path, "wb") as f:
        w = Writer(f, chunk_size=CHUNK_BYTES)
        with open(append_to, "rb") as src:
            _copy_with(w, _streamed(src, lost), method, list(cols), chans, ros2, append_to)
        w.finish()
    if not lost:
        return []
    return [f"{append_to}: not in the copy: {'; '.join(lost)}; the rest is copied"]


class _Unindexed(Exception):
    """The source cannot be read through its index (mcap's reader, a decompressor, a CRC failed)."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


def _why(exc: BaseException) -> str:
    """An exception in words, never empty (mcap's ``EndOfFile()`` has no message)."""
    from mcap.exceptions import EndOfFile

    text = str(exc).strip()
    if isinstance(exc, (EndOfFile, EOFError)) and not text:
        return "the file ends early"
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _indexed(src):
    """The source through mcap's public reader: (header, messages in log-time order, attachments, metadata)."""
    from mcap.reader import make_reader

    try:
        reader = make_reader(src, validate_crcs=True)   # a flipped bit is an error, not copied garbage
        header = reader.get_header()
    except Exception as exc:
        raise _Unindexed(_why(exc)) from None

    def guarded(it):
        try:
            yield from it()
        except Exception as exc:         # zstandard.ZstdError, lz4's RuntimeError, mcap's errors, struct.error
            raise _Unindexed(_why(exc)) from None

    return (header, guarded(lambda: reader.iter_messages(log_time_order=True)),
            guarded(reader.iter_attachments), guarded(reader.iter_metadata))


def _streamed(src, lost: list):
    """The source read as a stream of records, each chunk on its own: one that cannot be read is left out
    (appended to ``lost`` in words); a record whose framing is broken ends the copy (said in ``lost``)."""
    from mcap.records import Attachment, Channel, Chunk, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk

    reader = StreamReader(src, emit_chunks=True)
    schemas: dict = {}
    channels: dict = {}
    attachments: list = []
    metadata: list = []
    seen = [None]
    records = iter(reader.records)
    header = None
    try:
        header = next(records)
    except Exception as exc:
        raise LogFormatError(f"cannot read its header ({_why(exc)})") from None
    if not isinstance(header, Header):
        raise LogFormatError("its first record is not an MCAP header")

    def span(a: int, b: int) -> str:
        t0 = seen[0] if seen[0] is not None else a
        return f"{(a - t0) / 1e9:.3f} s to {(b - t0) / 1e9:.3f} s"

    def messages():
        while True:
            try:
                rec = next(records)
            except StopIteration:
                return
            except Exception as exc:
                lost.append(f"what follows byte {src.tell()}, where the file breaks off ({_why(exc)})")
                return
            for r in _chunk_records(rec, breakup_chunk, lost, span, src) if isinstance(rec, Chunk) else [rec]:
                if isinstance(r, Schema):
                    schemas[r.id] = r
                elif isinstance(r, Channel):
                    channels.setdefault(r.id, r)
                elif isinstance(r, Message) and r.channel_id in channels:
                    if seen[0] is None:
                        seen[0] = r.log_time
                    ch = channels[r.channel_id]
                    yield schemas.get(ch.schema_id), ch, r
                elif isinstance(r, Attachment):
                    attachments.append(r)
                elif isinstance(r, Metadata):
                    metadata.append(r)

    return header, messages(), iter(attachments), iter(metadata)


def _chunk_records(chunk, breakup_chunk, lost: list, span, src) -> list:
    """A chunk's records (its CRC checked), or none: then why, and the log-time span lost, go to ``lost``."""
    try:
        return breakup_chunk(chunk, validate_crc=True)
    except Exception as exc:
        from tiltlog.io.mcap_scan import chunk_record_size

        lost.append(f"the chunk at byte {src.tell() - chunk_record_size(chunk)}, corrupt ({_why(exc)}), with its messages from "
                    f"{span(chunk.message_start_time, chunk.message_end_time)}")
        return []


def _copy_with(w, source, method, names, chans, ros2: bool, path) -> None:
    """Copy ``source`` (header, messages, attachments, metadata) into writer ``w`` (started here) with the
    estimate channels merged in by log time."""
    header, messages, attachments, metadata = source
    if header.profile == "ros2" and not ros2:
        raise TiltlogError(f"{path}: an MCAP of profile ros2, which allows ROS 2 (CDR) messages only; "
                           "append the estimate with --ros2")
    w.start(profile=header.profile, library=f"tiltlog (copy of {header.library or 'an MCAP'})")
    schemas, channels = {}, {}
    by_name: dict[tuple[str, str], int] = {}   # one schema per (name, encoding): the source's reuse ours
    est = []
    taken = set()
    for (topic, enc, _, msgs), schema in zip(chans, _register(w, method, names, chans, by_name)):
        est.append((w.register_channel(topic, enc, schema, _channel_metadata(enc)), msgs))
        taken.add(topic)
    est_msgs = sorted(((t, cid, d) for cid, msgs in est for t, d in msgs), key=lambda x: x[0])
    k = 0
    for sch, ch, msg in messages:
        if ch.topic in taken:
            raise TiltlogError(f"{path}: already has topic {ch.topic}; write the estimate to a new file")
        if sch is not None and sch.id not in schemas:
            key = (sch.name, sch.encoding)
            if key not in by_name:
                by_name[key] = w.register_schema(sch.name, sch.encoding, sch.data)
            schemas[sch.id] = by_name[key]
        if ch.id not in channels:
            channels[ch.id] = w.register_channel(ch.topic, ch.message_encoding,
                                                 schemas.get(ch.schema_id, 0), dict(ch.metadata))
        while k < len(est_msgs) and est_msgs[k][0] <= msg.log_time:
            t_ns, cid, data = est_msgs[k]
            w.add_message(cid, log_time=t_ns, data=data, publish_time=t_ns)
            k += 1
        w.add_message(channels[ch.id], log_time=msg.log_time, data=msg.data,
                      publish_time=msg.publish_time, sequence=msg.sequence)
    for t_ns, cid, data in est_msgs[k:]:
        w.add_message(cid, log_time=t_ns, data=data, publish_time=t_ns)
    for a in attachments:
        w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
    added = [(topic, name, len(msgs), [t for t, _ in msgs]) for topic, _, name, msgs in chans]
    for m in metadata:
        meta = dict(m.metadata)
        if m.name == "rosbag2" and "serialized_metadata" in meta:  # rosbag2's own record: kept true
            from tiltlog.io.bag_append import updated_bag_metadata

            meta["serialized_metadata"] = updated_bag_metadata(meta["serialized_metadata"], added)
        w.add_metadata(m.name, meta)


def write_estimate_file(path: str | os.PathLike, method: str, t_s: np.ndarray, quantities: Mapping[str, np.ndarray],
                        *, t0_ns: int | None = None, ros2: bool = False, append_to: str | os.PathLike | None = None,
                        time_column: tuple[str, str] = ("time_s", "s"),
                        inputs: Mapping[str, np.ndarray] | None = None, t_ns: np.ndarray | None = None) -> list[str]:
    """Write one method's estimate, format by extension, atomically (see the module docstring); its warnings.

    Parameters
    ----------
    path : str or os.PathLike
        ``.csv`` or ``.mcap``; with ``append_to`` a rosbag2 directory, the new bag directory.
    method : str
        The method's name (topic names).
    t_s : numpy.ndarray
        Grid time in s from the log's start, shape (n,).
    quantities : Mapping of str to numpy.ndarray
        Some of :data:`QUANTITIES` (``theta_deg`` required), each shape (n,), internal units.
    t0_ns : int or None
        The source's time of ``t_s == 0`` in ns (``Log.t0_ns``); used only without ``t_ns``.
    ros2 : bool
        MCAP: ROS 2 ``std_msgs/msg/Float64`` topics in rad and rad/s instead of JSON.
    append_to : path, optional
        MCAP: write a copy of this source MCAP with the estimate topics added.
    time_column : (str, str)
        CSV: the time column's name and unit (s, ms, us, ns), see :func:`csv_time_column`.
    inputs : Mapping of str to numpy.ndarray, optional
        Some of :data:`INPUTS` (``fuse --inputs``), written after the quantities (CSV columns, JSON
        fields), every number to round-trip exactly; not for ROS 2 output.
    t_ns : numpy.ndarray of int, optional
        Shape (n,): each estimate's time on the source's clock (``Log.t_ns``, ``FuseResult.t_ns``),
        written as it is; default ``t0_ns + round(t_s * 1e9)``.

    Returns
    -------
    list of str
        Warnings: with ``append_to``, what of the source could not be read and is not in the copy.

    Raises
    ------
    TiltlogError
        Unknown extension, options that do not fit it, ``append_to`` being ``path`` itself, a
        source whose header cannot be read.
    """
    t, cols = _check(t_s, quantities)
    if inputs:
        bad = [k for k in inputs if k not in INPUTS]
        if bad:
            raise ValueError(f"unknown input {bad}; inputs are {list(INPUTS)}")
        if ros2:
            raise TiltlogError(f"{path}: the filter's inputs are written to CSV or JSON MCAP, not ROS 2 topics")
        cols.update({k: np.asarray(v, dtype=np.float64) for k, v in inputs.items()})
        if any(c.shape != t.shape for c in cols.values()):
            raise ValueError("each input must have the shape of t_s")
    if t_ns is None:
        ns = estimate_times_ns(t, t0_ns)
    else:
        ns = np.asarray(t_ns)
        if ns.shape != t.shape or ns.dtype.kind not in "iu":
            raise ValueError("t_ns must be integers of the shape of t_s")
        ns = ns.astype(np.int64)
    ext = Path(path).suffix.lower()
    if ext == ".csv":
        if ros2 or append_to is not None:
            raise TiltlogError(f"{path}: --ros2 and --append need an .mcap output")
        _write_csv(path, ns, cols, time_column)
        return []
    elif append_to is not None and Path(append_to).is_dir():
        from tiltlog.io.bag_append import append_to_bag_dir

        if not ros2:
            raise TiltlogError(f"{append_to}: a rosbag2 holds ROS 2 (CDR) messages only; append the estimate with "
                               "--ros2")
        append_to_bag_dir(append_to, path, _messages(method, ns, cols, ros2=True))
        return []
    elif ext == ".mcap":
        if append_to is not None:
            if Path(path).exists() and os.path.samefile(path, append_to):
                raise TiltlogError(f"{path}: --append writes a copy; -o must not be the source log")
        try:
            return _write_mcap(path, method, ns, cols, ros2, append_to)
        except LogFormatError as exc:
            raise LogFormatError(f"{append_to}: cannot copy this MCAP to append the estimate ({exc})") from None
    else:
        raise LogFormatError(f"{path}: cannot write an estimate as {ext or 'a file without extension'!r}; "
                             "use .csv or .mcap")
