"""Writers for logs (CSV, MCAP-JSON, MCAP-ROS 2) and for fused estimates. All write atomically.

File conventions
----------------
csv
    Header ``time_s,tilt_deg,gyro_dps,encoder_deg,truth_deg`` (the channels
    present, in that order). When every channel has the same timestamps, one
    dense row per sample; otherwise one row per timestamp of the union, a cell
    left empty where that channel has no sample. Numbers are written with
    ``repr`` (shortest round-trip form), so reading them back gives the same floats.
mcap (JSON)
    Topics ``/tilt``, ``/gyro``, ``/encoder``, ``/truth``; message encoding ``json``,
    schema encoding ``jsonschema`` (schema ``tiltlog/Sample``); each message
    ``{"stamp": {"sec": S, "nanosec": NS}, "value": V}`` with V in deg or deg/s and
    log time = publish time = the stamp in ns.
ros2 (CDR, profile ``ros2``)
    ``/imu/data`` ``sensor_msgs/msg/Imu`` (header.stamp, angular_velocity.y = gyro in
    rad/s, orientation_covariance[0] = -1: no orientation), ``/joint_states``
    ``sensor_msgs/msg/JointState`` (header.stamp, name ``['pendulum']``,
    position[0] = encoder in rad), ``/tilt/pitch_deg`` and ``/truth/angle_deg``
    ``std_msgs/msg/Float64`` in degrees (no header: their time is the log time).
Times are stored as integer nanoseconds in MCAP (``sec`` = floor, ``nanosec`` the
rest, rounded), so times that are whole nanoseconds round-trip exactly.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Mapping

import numpy as np
from mcap.writer import Writer as McapWriter
from mcap_ros2.writer import Writer as Ros2Writer

from tiltlog.errors import LogFormatError
from tiltlog.io.atomic import atomic_write
from tiltlog.io.mcap_bulk import write_messages
from tiltlog.io.ros2_msgs import FLOAT64, IMU, JOINT_STATE
from tiltlog.log import RawChannel

__all__ = ["CSV_COLUMNS", "JSON_TOPICS", "ROS2_TOPICS", "write_channels", "write_estimate", "seconds_to_ns"]

CSV_COLUMNS = {"time": "time_s", "tilt": "tilt_deg", "gyro": "gyro_dps", "encoder": "encoder_deg", "truth": "truth_deg"}
JSON_TOPICS = {"tilt": "/tilt", "gyro": "/gyro", "encoder": "/encoder", "truth": "/truth"}
ROS2_TOPICS = {"gyro": "/imu/data", "encoder": "/joint_states", "tilt": "/tilt/pitch_deg", "truth": "/truth/angle_deg"}
_ORDER = ("tilt", "gyro", "encoder", "truth")
#: Uncompressed chunk size: small enough that a file cut by a crash loses little.
CHUNK_BYTES = 64 * 1024
_JSON_SCHEMA = {
    "type": "object",
    "properties": {
        "stamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nanosec": {"type": "integer"}}},
        "value": {"type": "number"},
    },
}


def seconds_to_ns(t_s: np.ndarray) -> np.ndarray:
    """Seconds (float) to integer nanoseconds, exact for times that are whole ns; shape kept."""
    t = np.asarray(t_s, dtype=np.float64)
    sec = np.floor(t)
    ns = np.rint((t - sec) * 1e9).astype(np.int64)
    return sec.astype(np.int64) * 1_000_000_000 + ns


def _fmt(values: np.ndarray) -> list[str]:
    return [repr(x) for x in np.asarray(values, dtype=np.float64).tolist()]


def _ordered(channels: Mapping[str, RawChannel]) -> list[str]:
    unknown = set(channels) - set(_ORDER)
    if unknown:
        raise ValueError(f"unknown channel(s) {sorted(unknown)}; channels are {_ORDER}")
    return [c for c in _ORDER if c in channels]


def _write_csv(path, channels: Mapping[str, RawChannel]) -> None:
    names = _ordered(channels)
    times = [np.asarray(channels[c].t_s, dtype=np.float64) for c in names]
    header = ",".join([CSV_COLUMNS["time"]] + [CSV_COLUMNS[c] for c in names])
    if all(t.shape == times[0].shape and np.array_equal(t, times[0]) for t in times):
        cols = [_fmt(times[0])] + [_fmt(channels[c].values) for c in names]
    else:
        union = np.unique(np.concatenate(times))
        cols = [_fmt(union)]
        for c, t in zip(names, times):
            cells = [""] * union.size
            pos = np.searchsorted(union, t)
            for p, s in zip(pos.tolist(), _fmt(channels[c].values)):
                cells[p] = s
            cols.append(cells)
    with atomic_write(path, "w") as f:
        f.write(header + "\n")
        f.writelines(",".join(row) + "\n" for row in zip(*cols))


def _merged_arrays(channels: Mapping[str, RawChannel], names: list[str]):
    """Channel index, ns and value of every sample as arrays, in time order (ties in channel order)."""
    ns = [seconds_to_ns(channels[c].t_s) for c in names]
    if any(a.size and a.min() < 0 for a in ns):
        raise ValueError("MCAP times must not be negative (log time is an unsigned ns count)")
    which = np.concatenate([np.full(a.size, i) for i, a in enumerate(ns)])
    all_ns = np.concatenate(ns)
    vals = np.concatenate([np.asarray(channels[c].values, dtype=np.float64) for c in names])
    order = np.lexsort((which, all_ns))
    return which[order], all_ns[order], vals[order]


def _merged(channels: Mapping[str, RawChannel], names: list[str]):
    """(channel, ns, value) for every sample, in time order (ties in channel order)."""
    which, all_ns, vals = _merged_arrays(channels, names)
    return zip(which.tolist(), all_ns.tolist(), vals.tolist())


def _json_number(v: float) -> str:
    """``json.dumps(v)``: the shortest repr, ``NaN`` / ``Infinity`` / ``-Infinity`` for the others."""
    return repr(v) if math.isfinite(v) else json.dumps(v)


def _write_mcap_json(path, channels: Mapping[str, RawChannel]) -> None:
    names = _ordered(channels)
    which, all_ns, vals = _merged_arrays(channels, names)
    sec, nsec = np.divmod(all_ns, 1_000_000_000)
    # each message exactly as json.dumps({"stamp": {"sec": S, "nanosec": NS}, "value": V}) writes it
    values = vals.tolist()
    text = [repr(v) for v in values] if np.isfinite(vals).all() else [_json_number(v) for v in values]
    data = [('{"stamp": {"sec": %d, "nanosec": %d}, "value": %s}' % m).encode()
            for m in zip(sec.tolist(), nsec.tolist(), text)]
    with atomic_write(path, "wb") as f:
        write_messages(f, [("tiltlog/Sample", "jsonschema", json.dumps(_JSON_SCHEMA).encode())],
                       [(JSON_TOPICS[c], "json", 1) for c in names], which, all_ns, data, chunk_bytes=CHUNK_BYTES)


def _ros2_message(channel: str, t_ns: int, value: float) -> dict:
    sec, nsec = divmod(t_ns, 1_000_000_000)
    header = {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": "base_link"}
    if channel == "gyro":
        zeros = [0.0] * 9
        return {"header": header, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                "orientation_covariance": [-1.0] + [0.0] * 8,
                "angular_velocity": {"x": 0.0, "y": float(np.deg2rad(value)), "z": 0.0},
                "angular_velocity_covariance": zeros,
                "linear_acceleration": {"x": 0.0, "y": 0.0, "z": 0.0}, "linear_acceleration_covariance": zeros}
    if channel == "encoder":
        return {"header": header, "name": ["pendulum"], "position": [float(np.deg2rad(value))],
                "velocity": [], "effort": []}
    return {"data": value}


def _write_ros2(path, channels: Mapping[str, RawChannel]) -> None:
    names = _ordered(channels)
    with atomic_write(path, "wb") as f:
        w = Ros2Writer(f, chunk_size=CHUNK_BYTES)
        defs = {"gyro": ("sensor_msgs/msg/Imu", IMU), "encoder": ("sensor_msgs/msg/JointState", JOINT_STATE),
                "tilt": ("std_msgs/msg/Float64", FLOAT64), "truth": ("std_msgs/msg/Float64", FLOAT64)}
        schemas = {}
        for c in names:
            key = defs[c][0]
            if key not in schemas:
                schemas[key] = w.register_msgdef(*defs[c])
        for i, t_ns, v in _merged(channels, names):
            c = names[i]
            w.write_message(ROS2_TOPICS[c], schemas[defs[c][0]], _ros2_message(c, t_ns, v),
                            log_time=t_ns, publish_time=t_ns)
        w.finish()


def write_channels(path: str | os.PathLike, channels: Mapping[str, RawChannel], fmt: str) -> None:
    """Write raw channels (internal units, own timestamps) as a log file.

    Parameters
    ----------
    path : str or os.PathLike
        Output file; written atomically (temp file + rename).
    channels : Mapping of str to RawChannel
        Any of tilt, gyro, encoder, truth.
    fmt : {"csv", "mcap", "ros2"}
        See the module docstring for each format's conventions.
    """
    writers = {"csv": _write_csv, "mcap": _write_mcap_json, "ros2": _write_ros2}
    if fmt not in writers:
        raise ValueError(f"format {fmt!r}: choose csv, mcap or ros2")
    if not channels:
        raise ValueError("no channels to write")
    writers[fmt](path, channels)


def write_estimate(path: str | os.PathLike, t_s: np.ndarray, theta_deg: np.ndarray,
                   bias_dps: np.ndarray | None = None, inputs: Mapping[str, np.ndarray] | None = None) -> None:
    """Write a fused estimate, format by extension (atomically).

    ``.csv``: columns ``t,theta_deg[,bias_dps]`` (t in s). ``.mcap``: topic ``/estimate``,
    JSON messages ``{"stamp": {...}, "theta_deg": ..., "bias_dps": ...}``. ``inputs`` (``fuse --inputs``)
    adds columns / fields after those, e.g. ``gyro_dps, tilt_deg, tilt_new`` (boolean columns as 0/1).
    Every number is written to round-trip exactly (shortest repr, at most 17 significant digits).
    """
    ext = Path(path).suffix.lower()
    t = np.asarray(t_s, dtype=np.float64)
    cols = {"theta_deg": np.asarray(theta_deg, dtype=np.float64)}
    if bias_dps is not None:
        cols["bias_dps"] = np.asarray(bias_dps, dtype=np.float64)
    for k, v in (inputs or {}).items():
        v = np.asarray(v)
        cols[k] = v.astype(np.int64) if v.dtype == bool else v.astype(np.float64)
    if any(c.shape != t.shape for c in cols.values()):
        raise ValueError("t_s, theta_deg, bias_dps and the inputs must have the same shape")
    if ext == ".csv":
        body = [_fmt(t)] + [[str(x) for x in c.tolist()] if c.dtype == np.int64 else _fmt(c) for c in cols.values()]
        with atomic_write(path, "w") as f:
            f.write(",".join(["t", *cols]) + "\n")
            f.writelines(",".join(row) + "\n" for row in zip(*body))
    elif ext == ".mcap":
        ns = seconds_to_ns(t)
        with atomic_write(path, "wb") as f:
            w = McapWriter(f, chunk_size=CHUNK_BYTES)
            w.start(profile="", library="tiltlog")
            schema = w.register_schema("tiltlog/Estimate", "jsonschema", b'{"type": "object"}')
            cid = w.register_channel("/estimate", "json", schema)
            lists = {k: v.tolist() for k, v in cols.items()}
            for i, t_ns in enumerate(ns.tolist()):
                sec, nsec = divmod(t_ns, 1_000_000_000)
                msg = {"stamp": {"sec": sec, "nanosec": nsec}, **{k: v[i] for k, v in lists.items()}}
                w.add_message(cid, log_time=t_ns, data=json.dumps(msg).encode(), publish_time=t_ns)
            w.finish()
    else:
        raise LogFormatError(f"{path}: cannot write an estimate as {ext or 'a file without extension'!r}; "
                             "use .csv or .mcap")
