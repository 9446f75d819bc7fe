"""MCAP reader: JSON-encoded and ROS 2 (CDR) messages, one channel per ``TOPIC.FIELD.PATH``.

* The file is read as a stream (:class:`mcap.stream_reader.StreamReader`), never via
  its index, so a file truncated by a crash (no summary, no footer, a chunk cut in
  half) is read up to the first broken record, with a warning saying how many
  messages were recovered.
* SOURCE syntax: ``TOPIC.FIELD.PATH`` with ``[i]`` indexing, e.g.
  ``/imu/data.angular_velocity.y``, ``/joint_states.position[0]``,
  ``/tilt/pitch_deg.data``. A bare topic uses the schema's default field
  (``value`` for our JSON, ``data`` for std_msgs, ``angular_velocity.y`` for
  Imu, ``position[0]`` for JointState).
* Units (REP 103): ``sensor_msgs/msg/Imu`` angular velocity is rad/s, ``JointState``
  position rad (velocity rad/s); otherwise a unit suffix in the field or topic
  name (``/tilt/pitch_deg``), otherwise internal units (deg, deg/s).
  ``--unit`` overrides.
* Timestamps (``time_source``): ``None`` = auto (``header.stamp`` -- or a top-level
  ``stamp`` in JSON -- when the message has one, else log time), ``"header"``,
  ``"log"``, ``"publish"``. Messages are taken in log-time order.
* Speed: chunks are split here and message fields read with numpy; ROS 2 messages of
  the types in :data:`tiltlog.io.cdr.FAST_TYPES` are read vectorised
  (:func:`tiltlog.io.cdr.read_fields`). Anything irregular goes through mcap's and
  mcap_ros2's own code, so results and errors are theirs, only faster.
"""

from __future__ import annotations

import os
import re
from dataclasses import replace

import numpy as np
from mcap_ros2.decoder import DecoderFactory

from tiltlog.errors import ChannelNotFound, LogFormatError, UnitError
from tiltlog.io import cdr, json_columns
from tiltlog.io.clean import monotonic_keep
from tiltlog.io.mcap_paths import (JOINT_STATE, JointName, _by_name, _fields, _get, not_a_number, parse_source,
                                   path_text, slash_path)
from tiltlog.io.mcap_scan import MCAP_MAGIC, scan_files
from tiltlog.io.topics import TopicColumns
from tiltlog.io.quaternion import (ANGLE_OF_COMPONENT, COMPONENTS, DERIVED, derived_unit, euler_from_quaternion,
                                   is_quaternion)
from tiltlog.io.rosbag2 import bag_files
from tiltlog.io.spec import ChannelSpec, parse_unit, to_internal, unit_from_name
from tiltlog.log import RawChannel, TimeSource

__all__ = ["MCAP_MAGIC", "TIME_SOURCES", "JointName", "is_mcap", "mcap_profile", "read_mcap_channels",
           "read_topic_channels", "parse_source", "path_text",
           "slash_path"]

TIME_SOURCES = (None, "header", "log", "publish")
_DEFAULT_UNIT = {"tilt": "deg", "gyro": "deg/s", "encoder": "deg", "truth": "deg"}
_KEYWORDS = {"tilt": ("tilt", "pitch", "inclinometer"), "gyro": ("gyro",),
             "encoder": ("encoder", "enc", "joint_states"), "truth": ("truth", "ground_truth")}
_IMU = ("sensor_msgs/msg/Imu", "sensor_msgs/Imu")
_JOINT = JOINT_STATE
#: Read ROS 2 messages of :data:`tiltlog.io.cdr.FAST_TYPES` with numpy. Same numbers either
#: way; False forces the generic mcap_ros2 decoder (tests and benchmarks compare the two).
USE_FAST_CDR = True
#: Read JSON topics whose messages share one shape in bulk (:mod:`tiltlog.io.json_columns`). Same
#: numbers either way; False decodes one message at a time (tests and benchmarks compare the two).
USE_BULK_JSON = True


def is_mcap(path: str | os.PathLike) -> bool:
    """True when the file starts with the MCAP magic bytes."""
    with open(path, "rb") as f:
        return f.read(len(MCAP_MAGIC)) == MCAP_MAGIC


def mcap_profile(path: str | os.PathLike) -> str:
    """The profile in an MCAP file's header record (``"ros2"``, ``""``, ...)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        try:
            return make_reader(f).get_header().profile
        except Exception:  # a file whose header cannot be read: the copy says why
            return ""


def _has_stamp(msg) -> bool:
    try:
        if isinstance(msg, dict):
            s = msg.get("header", {}).get("stamp") if "header" in msg else msg.get("stamp")
            return isinstance(s, dict) and "sec" in s
        return hasattr(msg.header.stamp, "sec")
    except AttributeError:
        return False


def _stamp_ns(msg) -> int:
    if isinstance(msg, dict):
        s = msg["header"]["stamp"] if "header" in msg else msg["stamp"]
        return int(s["sec"]) * 1_000_000_000 + int(s["nanosec"])
    s = msg.header.stamp
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)


def _default_field(topic: TopicColumns, channel: str, first) -> str | None:
    name = topic.schema_name
    if name in _IMU:
        return "angular_velocity.y" if channel == "gyro" else None
    if name in _JOINT:
        return "position[0]" if channel == "encoder" else None
    keys = _fields(first)
    for key in ("value", "data"):
        if key in keys:
            return key
    return None


def _example(msg, channel: str) -> str:
    """A numeric field path this message has, for a message that asks for one (an angle for angle channels)."""
    from tiltlog.io.inventory import numeric_paths

    paths = numeric_paths(msg)
    if channel != "gyro":
        derived = [p for p in paths if p.endswith(".pitch") or p == "pitch"]
        if derived:
            return derived[0]
    if channel == "gyro":
        rates = [p for p in paths if p.startswith(("angular_velocity", "velocity"))]
        if rates:
            return rates[0]
    return paths[0] if paths else "FIELD"


def _joint_ranges(topic: TopicColumns, head: str, n: int, factory, sample: int = 64) -> list[float]:
    """Range (max - min) of each of the ``n`` joints of ``head`` (``position``, ...) over messages spread
    evenly over the topic; 0 for a joint that does not move, or whose values are missing."""
    count = len(topic.messages)
    idx = np.unique(np.linspace(0, count - 1, min(count, sample)).round().astype(int))
    decode = topic.decoder(factory)
    rows = []
    for i in idx.tolist():
        msg = decode(topic.messages.data(i))
        vals = msg.get(head) if isinstance(msg, dict) else getattr(msg, head, None)
        if vals is not None and len(vals) == n:
            rows.append([float(v) for v in vals])
    if not rows:
        return [0.0] * n
    a = np.asarray(rows)
    with np.errstate(invalid="ignore"):
        span = np.nanmax(a, axis=0) - np.nanmin(a, axis=0)
    return [float(x) if np.isfinite(x) else 0.0 for x in span]


def _tokens(topic: str) -> set[str]:
    parts = [p for p in topic.lower().split("/") if p]
    return set(parts) | {w for p in parts for w in re.split(r"[_\-.]+", p) if w}


def _discover(topics: dict[str, TopicColumns], channel: str, factory) -> tuple[str, str] | None:
    cands = []
    for name, topic in topics.items():
        if not topic.messages:
            continue
        schema_hit = (channel == "gyro" and topic.schema_name in _IMU) or (channel == "encoder" and topic.schema_name in _JOINT)
        words = _tokens(name)
        if not (schema_hit or any(k in words for k in _KEYWORDS[channel])):
            continue
        try:
            first = topic.decoder(factory)(topic.messages.data(0))
        except Exception:
            continue
        fld = _default_field(topic, channel, first)
        if fld is not None:
            score = 3 if name.lower() == f"/{channel}" else 2 if any(k in words for k in _KEYWORDS[channel]) else 1
            cands.append((score, name, fld))
    if not cands:
        return None
    best = max(c[0] for c in cands)
    top = [c for c in cands if c[0] == best]
    if len(top) > 1:
        listing = ", ".join(f"{c[1]}.{c[2]}" for c in top)
        raise ChannelNotFound(f"ambiguous {channel} channel: {listing} all look like it; choose with --map {channel}=TOPIC.FIELD")
    return top[0][1], top[0][2]


def _unit(topic: TopicColumns, tokens: list, channel: str, spec: ChannelSpec) -> str:
    if channel in spec.units:
        return parse_unit(spec.units[channel], channel)[0]
    head = tokens[0] if tokens else ""
    derived = derived_unit(tokens[-1]) if tokens and isinstance(tokens[-1], str) else None
    if derived is not None:
        unit = derived
    elif topic.schema_name in _IMU and head == "angular_velocity":
        unit = "rad/s"
    elif topic.schema_name in _JOINT and head in ("position", "velocity"):
        unit = "rad" if head == "position" else "rad/s"
    else:
        last = next((t for t in reversed(tokens) if isinstance(t, str)), "")
        unit = unit_from_name(last, channel) or unit_from_name(topic.topic, channel) or _DEFAULT_UNIT[channel]
    parse_unit(unit, channel)  # a JointState position mapped to the gyro is an error, not a silent wrong unit
    return unit


def _resolve(source: str, topics: dict[str, TopicColumns], channel: str, factory) -> tuple[str, str]:
    names = sorted(topics, key=len, reverse=True)
    topic = next((n for n in names if source == n or source.startswith((n + ".", n + "[", n + "/"))), None)
    if topic is None:
        listing = ", ".join(f"{n} ({t.schema_name or t.message_encoding})" for n, t in sorted(topics.items()))
        raise ChannelNotFound(f"--map {channel}={source}: no such topic; topics are {listing or 'none'}")
    rest = source[len(topic):]
    rest = slash_path(rest, topics[topic].schema_name) if rest.startswith("/") else rest.lstrip(".")
    if not rest:
        t = topics[topic]
        if not t.messages:
            raise ChannelNotFound(f"--map {channel}={source}: topic {topic} has no messages")
        first = t.decoder(factory)(t.messages.data(0))
        rest = _default_field(t, channel, first) or ""
        if not rest:
            raise ChannelNotFound(f"--map {channel}={source}: say which field, e.g. {topic}."
                                  f"{_example(first, channel)}; fields are {', '.join(_fields(first))}")
    return topic, rest


def _extract_fast(topic: TopicColumns, tokens: list, time_source, order: np.ndarray):
    """(t_ns, values, kind) read vectorised, or None when the generic decoder must do it."""
    layout = topic.layout() if USE_FAST_CDR else None
    if layout is None:
        return None
    msgs = topic.messages
    stamped = cdr.has_stamp(layout)
    kind = time_source if time_source is not None else ("header" if stamped else "log")
    if kind == "header" and not stamped:
        return None  # the generic path raises the error that says so
    got = cdr.read_fields(layout, msgs.u8, msgs.start[order], msgs.size[order], tokens, kind == "header")
    if got is None:
        return None
    vals, t_ns = got
    if kind != "header":
        t = (msgs.log_time if kind == "log" else msgs.publish_time)[order]
        if t.size and t.max() > np.iinfo(np.int64).max:
            return None
        t_ns = t.astype(np.int64)
    return t_ns, vals, kind


def _extract_json(topic: TopicColumns, tokens: list, time_source, order: np.ndarray):
    """(t_ns, values, kind) of a JSON topic read in bulk (:mod:`tiltlog.io.json_columns`), or None."""
    if not USE_BULK_JSON or topic.message_encoding != "json":
        return None
    msgs = topic.messages
    first = json_columns.first_message(msgs.data(int(order[0])))
    if not isinstance(first, dict):
        return None
    leaves = json_columns.numeric_leaves(first)
    path = tuple(tokens)
    stamped = _has_stamp(first)
    kind = time_source if time_source is not None else ("header" if stamped else "log")
    base = ("header", "stamp") if "header" in first else ("stamp",)
    stamp = [(*base, "sec"), (*base, "nanosec")] if kind == "header" else []
    if path not in leaves or (kind == "header" and not stamped) or any(p not in leaves for p in stamp):
        return None  # the generic path gives the value or the error
    cols = json_columns.read_columns(msgs.u8, msgs.start[order], msgs.size[order], first)
    if cols is None:
        return None
    vals = cols[leaves.index(path)].astype(np.float64)
    if kind == "header":
        sec, nsec = (cols[leaves.index(p)] for p in stamp)
        if sec.dtype != np.int64 or nsec.dtype != np.int64 or (sec.size and np.abs(sec).max() > 9_000_000_000):
            return None
        return sec * 1_000_000_000 + nsec, vals, kind
    t = (msgs.log_time if kind == "log" else msgs.publish_time)[order]
    if t.size and t.max() > np.iinfo(np.int64).max:
        return None
    return t.astype(np.int64), vals, kind


def _damage_text(damage, topics, path: str = "") -> str:
    """The chunks a scan skipped, in words: where each is and the log-time span lost (s from the first message)."""
    firsts = [int(t.messages.log_time.min()) for t in topics.values() if t.messages is not None and len(t.messages)]
    firsts += [c.start_ns for c in damage.lost]
    t0 = min(firsts) if firsts else 0
    parts = []
    for c in damage.lost:
        a, b = (c.start_ns - t0) / 1e9, (c.end_ns - t0) / 1e9
        parts.append(f"the chunk at byte {c.offset}{f' of {os.path.basename(c.file)}' if c.file != path else ''} "
                     f"is corrupt ({c.reason}): its messages from {a:.3f} s to {b:.3f} s are lost "
                     f"({max(b - a, 0.0):.3f} s)")
    if not parts:
        return damage.truncated or "no readable message"
    n = len(parts)
    return (f"{n} corrupt chunk{'s' if n > 1 else ''} skipped: " if n > 1 else "") + "; ".join(parts)


def _quaternion_path(topic: TopicColumns, tokens: list, factory) -> bool:
    """True when ``tokens`` is ``PATH.roll|pitch|yaw[_deg]`` and PATH is a quaternion in this topic's messages."""
    if not tokens or not isinstance(tokens[-1], str) or tokens[-1] not in DERIVED or not topic.messages:
        return False
    first = topic.decoder(factory)(topic.messages.data(0))
    try:
        parent = _get(first, tokens[:-1], topic.topic)
    except ChannelNotFound:
        return False
    return is_quaternion(parent)


def _extract_orientation(topic: TopicColumns, tokens: list, channel: str, time_source, factory, truncated: bool,
                         warnings: list):
    """A derived angle: the four components read as four fields, then turned into the angle (rad)."""
    base = tokens[:-1]
    got = [_extract(topic, path_text([*base, c]), channel, time_source, factory, truncated,
                    warnings if i == 0 else [])
           for i, c in enumerate(COMPONENTS)]
    t_ns, _, kind = got[0]
    return t_ns, euler_from_quaternion(*(g[1] for g in got), DERIVED[tokens[-1]][0]), kind


def _extract(topic: TopicColumns, path_text: str, channel: str, time_source, factory, truncated: bool, warnings: list):
    tokens = parse_source(path_text)
    if _quaternion_path(topic, tokens, factory):
        t_ns, vals, kind = _extract_orientation(topic, tokens, channel, time_source, factory, truncated, warnings)
        if DERIVED[tokens[-1]][1] == "deg":
            vals = np.rad2deg(vals)
        return t_ns, vals, kind
    decode = topic.decoder(factory)
    msgs = topic.messages
    order = np.argsort(msgs.log_time, kind="stable")
    name = topic.topic
    fast = (_extract_fast(topic, tokens, time_source, order)
            or _extract_json(topic, tokens, time_source, order)) if len(msgs) else None
    if fast is not None:
        t_ns, vals, kind = fast
    else:
        t_ns, vals, kind = _extract_generic(topic, tokens, path_text, decode, order, time_source, truncated, warnings)
    keep, msgs_w = monotonic_keep(t_ns, lambda i: f"message {i}", f"topic {name} ({kind} time)")
    warnings += msgs_w
    if keep is not None:
        t_ns, vals = t_ns[keep], vals[keep]
    return t_ns, vals, kind or "log"


def _extract_generic(topic: TopicColumns, tokens: list, path_text: str, decode, order: np.ndarray, time_source,
                     truncated: bool, warnings: list):
    """One message at a time through the generic decoder (JSON, other types, anything irregular)."""
    msgs = topic.messages
    name = topic.topic
    log_times, publish_times = msgs.log_time[order].tolist(), msgs.publish_time[order].tolist()
    t_ns = np.empty(len(msgs), dtype=np.int64)
    vals = np.empty(len(msgs), dtype=np.float64)
    kind = time_source
    bad = np.zeros(len(msgs), dtype=bool)
    for i, j in enumerate(order.tolist()):
        try:
            obj = decode(msgs.data(j))
        except Exception as exc:
            if truncated:
                bad[i] = True
                continue
            raise LogFormatError(f"topic {name}: message {i} cannot be decoded ({exc})") from None
        if kind is None:
            kind = "header" if _has_stamp(obj) else "log"
        if kind == "header":
            if not _has_stamp(obj):
                raise LogFormatError(f"topic {name} ({topic.schema_name}) has no header.stamp; use --time-source log")
            t_ns[i] = _stamp_ns(obj)
        else:
            t_ns[i] = log_times[i] if kind == "log" else publish_times[i]
        v = _get(obj, tokens, f"{name}")
        try:
            vals[i] = float(v)
        except (TypeError, ValueError):
            parent = _get(obj, tokens[:-1], f"{name}") if len(tokens) > 1 else obj
            raise ChannelNotFound(not_a_number(f"{name}.{path_text}", v, parent)) from None
    if bad.any():
        t_ns, vals = t_ns[~bad], vals[~bad]
        warnings.append(f"topic {name}: {int(bad.sum())} damaged message(s) skipped")
    return t_ns, vals, kind


def read_mcap_channels(
    path: str | os.PathLike, spec: ChannelSpec | None = None, time_source: str | None = None
) -> tuple[dict[str, RawChannel], TimeSource, list[str]]:
    """Read an MCAP log into one :class:`RawChannel` per channel found.

    Parameters
    ----------
    path : str or os.PathLike
        The MCAP file (never modified; may be truncated), or a rosbag2 directory
        (``metadata.yaml`` and its ``.mcap`` files, read in order as one recording).
    spec : ChannelSpec, optional
        ``--map CHANNEL=TOPIC.FIELD`` / ``--unit`` choices; defaults discover topics.
    time_source : {None, "header", "log", "publish"}
        None: header stamp when the message has one, else log time.

    Returns
    -------
    channels : dict of str to RawChannel
    time_source : TimeSource
        Kind ``"header"``, ``"log"``, ``"publish"``, or ``"mixed"``
        (``str()``: ``"header (gyro, encoder); log (tilt)"``).
    warnings : list of str

    Raises
    ------
    LogFormatError
        Not an MCAP (bad magic), unsupported encoding, undecodable message.
    ChannelNotFound
        Unknown topic or field (the message lists what exists); tilt or gyro not found.
    UnitError
        ``--map time`` / ``--unit time`` (MCAP time comes from ``time_source``), a bad field path.
    """
    spec = spec or ChannelSpec()
    if time_source not in TIME_SOURCES:
        raise UnitError(f"time source {time_source!r}: choose header, log or publish")
    if "time" in spec.maps or "time" in spec.units:
        raise UnitError("--map time / --unit time apply to CSV logs; for MCAP choose --time-source header|log|publish")
    files = bag_files(path) if os.path.isdir(path) else [path]
    for f in files:
        if not is_mcap(f):
            raise LogFormatError(f"{f}: not an MCAP file (bad magic)")
    topics, damage, count = scan_files(files)
    truncated = damage.truncated if damage is not None else None
    warnings: list[str] = []
    if damage is not None and count == 0:
        raise LogFormatError(f"{path}: MCAP magic but no readable message ({_damage_text(damage, topics, str(path))})")
    if truncated:
        warnings.append(f"{path}: truncated MCAP ({truncated}); read as far as it goes: {count} message(s) "
                        f"recovered on {sum(1 for t in topics.values() if t.messages)} topic(s)")
    if damage is not None and damage.lost:
        warnings.append(f"{path}: {_damage_text(damage, topics, str(path))}; the rest was read")
    channels, tsrc, more = read_topic_channels(path, topics, spec, time_source, damaged_ok=damage is not None)
    return channels, tsrc, warnings + more


def read_topic_channels(path, topics: dict[str, TopicColumns], spec: ChannelSpec | None = None,
                        time_source: str | None = None, *, damaged_ok: bool = False
                        ) -> tuple[dict[str, RawChannel], TimeSource, list[str]]:
    """Find, map and decode the channels of a container already read into :class:`TopicColumns`.

    The part of :func:`read_mcap_channels` after the container is read, shared by every bag reader
    (MCAP, rosbag2 sqlite3, ROS 1): discovery, ``--map`` paths, units, time sources, joints.

    Parameters
    ----------
    path : str or os.PathLike
        The input, for messages.
    topics : dict of str to TopicColumns
    spec, time_source
        As in :func:`read_mcap_channels`.
    damaged_ok : bool
        Skip (with a warning) messages that cannot be decoded, instead of raising (a truncated file).
    """
    spec = spec or ChannelSpec()
    if time_source not in TIME_SOURCES:
        raise UnitError(f"time source {time_source!r}: choose header, log or publish")
    if "time" in spec.maps or "time" in spec.units:
        raise UnitError("--map time / --unit time apply to CSV logs; for MCAP choose --time-source header|log|publish")
    warnings: list[str] = []
    factory = DecoderFactory()
    channels: dict[str, RawChannel] = {}
    stamps: dict[str, np.ndarray] = {}
    kinds: dict[str, list[str]] = {}
    for channel in ("tilt", "gyro", "encoder", "truth"):
        if channel in spec.maps:
            hit = _resolve(spec.maps[channel], topics, channel, factory)
        else:
            hit = _discover(topics, channel, factory)
        if hit is None:
            continue
        name, fld = hit
        topic = topics[name]
        tokens = parse_source(fld)
        unit = _unit(topic, tokens, channel, spec)
        tokens, joints = _by_name(topic, tokens, channel, factory)
        label = f"{name}.{fld}"
        index = next((t for t in tokens if isinstance(t, int)), None)
        if joints is not None and len(joints) > 1 and index is not None:
            label += f" (joint {joints[index]!r})"
            if channel not in spec.maps:
                head = fld.split("[")[0]
                ranges = _joint_ranges(topic, head, len(joints), factory)
                others = [i for i in range(len(joints)) if i != index]
                best = max(others, key=lambda i: ranges[i])
                moves = (f"; {joints[index]!r} is constant, {joints[best]!r} moves" if ranges[index] == 0 < ranges[best]
                         else "")
                warnings.append(f"{channel}: {name} holds the joints {', '.join(repr(j) for j in joints)}; took "
                                f"{fld} ({joints[index]!r}){moves}; choose another with --map "
                                f"{channel}={name}.{head}[{joints[best]}]")
        if channel in ("tilt", "encoder", "truth") and tokens and tokens[-1] in COMPONENTS and topic.messages:
            parent = _get(topic.decoder(factory)(topic.messages.data(0)), tokens[:-1], name)
            if is_quaternion(parent):
                better = path_text([*tokens[:-1], ANGLE_OF_COMPONENT[tokens[-1]]])
                warnings.append(f"{channel}: {label} is a quaternion component (sin or cos of half an angle, "
                                f"not an angle); the angle is --map {channel}={name}.{better} (or .roll / .yaw)")
        t_ns, vals, kind = _extract(topic, path_text(tokens), channel, time_source, factory, damaged_ok, warnings)
        kinds.setdefault(kind, []).append(channel)
        stamps[channel] = t_ns
        channels[channel] = RawChannel(channel, t_ns, to_internal(vals, unit), label, unit)
    missing = [c for c in ("tilt", "gyro") if c not in channels]
    if missing:
        listing = ", ".join(f"{n} ({t.schema_name or t.message_encoding}, {len(t.messages)} msgs)"
                            for n, t in sorted(topics.items()))
        raise ChannelNotFound(f"{path}: no {' or '.join(missing)} channel found; topics are {listing or 'none'}; "
                              f"choose with --map {missing[0]}=TOPIC.FIELD")
    # integer nanoseconds until the common start is subtracted: epoch times as float seconds would
    # keep only 0.24 us, and every result would depend on when the bag was recorded
    t0 = min((int(t[0]) for t in stamps.values() if t.size), default=0)
    # (the origin is kept as RawChannel.t0_ns, so outputs can be written on the source's clock)
    channels = {c: replace(ch, t_s=(stamps[c] - t0).astype(np.float64) / 1e9, t0_ns=t0) for c, ch in channels.items()}
    return channels, TimeSource.from_kinds(kinds), warnings
