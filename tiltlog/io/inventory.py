"""Everything a log holds, for ``tiltlog info --all``: every topic (or CSV column) and numeric field.

(:func:`tiltlog.io.formats.list_log` picks the listing of a path's format; the readers build it with
:func:`topic_listing` or :func:`csv_listing`.)

Like ``mcap info`` plus what picking a channel needs: per topic its schema, message count and
rate (from log time); per numeric field its value range, so the axis that moves, the joint that
turns and the column that is empty stand out. Field paths are printed in ``--map`` syntax
(``/imu/data.angular_velocity.y``, ``/joint_states.position[pivot]``); a quaternion also gets its
derived ``roll`` / ``pitch`` / ``yaw`` in radians (``/imu/data.orientation.pitch``,
:mod:`tiltlog.io.quaternion`). For MCAP the ranges come
from up to :data:`SAMPLE_MESSAGES` messages spread evenly over each topic (decoding every message
of every field of a long bag would take minutes); the count says how many.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tiltlog.io.quaternion import euler_from_quaternion, is_quaternion


__all__ = ["SAMPLE_MESSAGES", "FieldRange", "TopicListing", "topic_listing", "csv_listing", "numeric_paths"]

#: Messages per topic decoded for the field ranges.
SAMPLE_MESSAGES = 400
#: Arrays longer than this are listed as one row ``name[0..n-1]`` (covariances).
_MAX_ELEMENTS = 4


@dataclass(frozen=True)
class FieldRange:
    """One numeric field: its ``--map`` path, and its range over ``n_values`` sampled values."""

    path: str
    min: float
    max: float
    n_values: int


@dataclass(frozen=True)
class TopicListing:
    """One MCAP topic with its numeric fields, or one CSV column (``topic`` = ``"column 'gyro'"``)."""

    topic: str
    schema: str
    n_messages: int
    rate_hz: float
    fields: tuple[FieldRange, ...]
    n_sampled: int


def _leaves(obj, prefix: str, out: dict, names: list | None = None) -> None:
    if isinstance(obj, bool) or obj is None:
        return
    if isinstance(obj, (int, float)):
        out.setdefault(prefix, []).append(float(obj))
        return
    if isinstance(obj, (bytes, bytearray, str)):
        return
    if isinstance(obj, dict):
        items = list(obj.items())
    elif isinstance(obj, (list, tuple, np.ndarray)):
        seq = list(obj)
        if not seq or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in seq):
            for i, x in enumerate(seq[:_MAX_ELEMENTS]):
                _leaves(x, f"{prefix}[{i}]", out)
            return
        if names is not None and len(names) == len(seq):
            for n, x in zip(names, seq):
                out.setdefault(f"{prefix}[{n}]", []).append(float(x))
        elif len(seq) > _MAX_ELEMENTS:
            out.setdefault(f"{prefix}[0..{len(seq) - 1}]", []).extend(float(x) for x in seq)
        else:
            for i, x in enumerate(seq):
                out.setdefault(f"{prefix}[{i}]", []).append(float(x))
        return
    else:
        items = [(k, getattr(obj, k)) for k in getattr(obj, "__slots__", ())]
    joint = None
    for k, v in items:
        if k == "name" and isinstance(v, (list, tuple)):
            joint = [str(x) for x in v]
    if is_quaternion(obj) and all(_is_num(v) for _, v in items):  # its derived angles, as --map reads them
        q = {k: float(v) for k, v in items}
        for angle in ("roll", "pitch", "yaw"):
            value = float(euler_from_quaternion(q["x"], q["y"], q["z"], q["w"], angle))
            out.setdefault(f"{prefix}.{angle}" if prefix else angle, []).append(value)
    for k, v in items:
        if k == "header" and not prefix:
            continue  # the stamp is time, not a signal
        _leaves(v, f"{prefix}.{k}" if prefix else str(k), out, joint if k in ("position", "velocity", "effort") else None)


def numeric_paths(msg) -> list[str]:
    """Every numeric field path of one decoded message, in ``--map`` syntax, in message order."""
    out: dict = {}
    _leaves(msg, "", out)
    return [p for p in out if ".." not in p]


def _is_num(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _rate(t_ns: np.ndarray) -> float:
    if t_ns.size < 2:
        return float("nan")
    span = float(int(t_ns.max()) - int(t_ns.min()))
    return (t_ns.size - 1) / span * 1e9 if span > 0 else float("nan")


def topic_listing(topics) -> list[TopicListing]:
    """The listing of a container read into :class:`~tiltlog.io.topics.TopicColumns` (``{name: topic}``)."""
    from mcap_ros2.decoder import DecoderFactory

    factory = DecoderFactory()
    out = []
    for name, t in sorted(topics.items()):
        m = t.messages
        n = len(m)
        idx = np.unique(np.linspace(0, n - 1, min(n, SAMPLE_MESSAGES)).round().astype(int)) if n else []
        values: dict[str, list] = {}
        try:
            decode = t.decoder(factory)
            for i in idx:
                _leaves(decode(m.data(int(i))), "", values)
        except Exception as exc:  # an undecodable topic is listed, without fields
            values = {}
            schema = f"{t.schema_name or t.message_encoding} (not decoded: {type(exc).__name__})"
        else:
            schema = t.schema_name or t.message_encoding
        fields = tuple(FieldRange(f"{name}.{k}", min(v), max(v), len(v)) for k, v in values.items() if v)
        out.append(TopicListing(name, schema, n, _rate(m.log_time.astype(np.int64)) if n else float("nan"),
                                fields, len(idx)))
    return out


def csv_listing(path, spec) -> list[TopicListing]:
    """The listing of a CSV log: one entry per column."""
    from tiltlog.io.csv import _read_frame, infer_time_unit
    from tiltlog.io.csv_sniff import sniff_layout, unit_token
    from tiltlog.io.spec import ChannelSpec, discover_columns

    spec = spec or ChannelSpec()
    lay = sniff_layout(path, spec.decimal, spec.skip_rows)
    frame = _read_frame(path, lay)
    stated = {c: u for c, u in ((c, unit_token(x)) for c, x in lay.units.items()) if u is not None}
    try:
        found = discover_columns(lay.names, spec, stated)
    except Exception:
        found = {}
    t = None
    if "time" in found:
        col, unit = found["time"]
        t = np.asarray(frame[col].to_numpy(), dtype=np.float64) if col in frame else None
        if t is not None and not unit:
            unit = infer_time_unit(t[np.isfinite(t)])[0]
        if t is not None:
            t = t * {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}[unit]
    out = []
    for col in frame.columns:
        v = _numeric(frame[col])
        ok = np.isfinite(v)
        n = int(ok.sum())
        rate = math.nan
        if t is not None and n >= 2:
            d = np.diff(t[ok & np.isfinite(t)])
            d = d[d > 0]
            rate = 1.0 / float(np.median(d)) if d.size else math.nan
        rng = (float(v[ok].min()), float(v[ok].max())) if n else (math.nan, math.nan)
        kind = "numeric" if n else "no numbers"
        out.append(TopicListing(f"column {col!r}", kind, n, rate, (FieldRange(f"{col}", *rng, n),), n))
    return out


def _numeric(series) -> np.ndarray:
    import pandas as pd

    return pd.to_numeric(series, errors="coerce").to_numpy(dtype=np.float64, na_value=np.nan)
