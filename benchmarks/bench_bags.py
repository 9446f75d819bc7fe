"""Benchmark: reading a rosbag2 in sqlite3 storage against the same bag in MCAP storage.

Usage::

    python benchmarks/bench_bags.py [--minutes 60] [--runs 3] [--dir /tmp/tiltlog-bench-bags] [--regen]

The bag (seeded; sensor_msgs/Imu, sensor_msgs/JointState and std_msgs/Float64, each at 1 kHz, with epoch
header stamps) is written once per storage by ``rosbags``' rosbag2 writer -- the same message bytes and
record times into a sqlite3 and an MCAP bag directory -- and reused. The messages are serialised by
``rosbags`` once (one of each type) and the stamps and values patched in with numpy, so that writing an
hour of 1 kHz messages takes minutes, not an hour. Then prints the median wall time of
``tiltlog.io.read_channels`` on each directory (runs interleaved, so load from other processes hits both
alike), their ratio (the target: sqlite3 within 2x of MCAP) -- of the medians, and the median of each
back-to-back pair's ratio (robust to load that changes between pairs) -- and whether both gave identical
channels.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import struct
import time
from pathlib import Path

import numpy as np

from tiltlog.io import read_channels
from tiltlog.io.spec import parse_spec

__all__ = ["make_bags", "main"]

RATE_HZ = 1000.0
T0_NS = 1_700_000_000_000_000_000
SPEC = parse_spec(["tilt=/tilt/pitch_deg.data", "encoder=/joint_states.position[pivot]"])


def _templates():
    """One CDR message of each type (rosbags-serialised) and the byte offsets of the fields to patch."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Time, Header, Vec, Quat = (T[n] for n in ("builtin_interfaces/msg/Time", "std_msgs/msg/Header",
                                               "geometry_msgs/msg/Vector3", "geometry_msgs/msg/Quaternion"))
    mark_sec, mark_ns, mark_v = 1_234_567_890, 987_654_321, 12345.6789
    head = Header(stamp=Time(sec=mark_sec, nanosec=mark_ns), frame_id="imu")
    z9 = np.zeros(9)
    imu = T["sensor_msgs/msg/Imu"](header=head, orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0),
                                   orientation_covariance=z9, angular_velocity=Vec(x=0.0, y=mark_v, z=0.0),
                                   angular_velocity_covariance=z9, linear_acceleration=Vec(x=0.0, y=0.0, z=9.81),
                                   linear_acceleration_covariance=z9)
    joint = T["sensor_msgs/msg/JointState"](header=Header(stamp=Time(sec=mark_sec, nanosec=mark_ns), frame_id=""),
                                            name=["wheel", "pivot"], position=np.array([0.3, mark_v]),
                                            velocity=np.zeros(2), effort=np.zeros(0))
    f64 = T["std_msgs/msg/Float64"](data=mark_v)
    out = {}
    for topic, msg in (("/imu/data", imu), ("/joint_states", joint), ("/tilt/pitch_deg", f64)):
        raw = bytes(ts.serialize_cdr(msg, msg.__msgtype__))
        at = {"sec": raw.find(struct.pack("<i", mark_sec)), "ns": raw.find(struct.pack("<I", mark_ns)),
              "v": raw.find(struct.pack("<d", mark_v))}
        out[topic] = (msg.__msgtype__, raw, at)
    return ts, out


def _payloads(raw: bytes, at: dict, t_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``len(t_ns)`` copies of ``raw`` with stamps and values patched in: shape (n, len(raw)) uint8."""
    buf = np.tile(np.frombuffer(raw, dtype=np.uint8), (t_ns.size, 1))
    if at["sec"] >= 0:
        buf[:, at["sec"]:at["sec"] + 4] = (t_ns // 10**9).astype("<i4").view(np.uint8).reshape(-1, 4)
        buf[:, at["ns"]:at["ns"] + 4] = (t_ns % 10**9).astype("<u4").view(np.uint8).reshape(-1, 4)
    buf[:, at["v"]:at["v"] + 8] = values.astype("<f8").view(np.uint8).reshape(-1, 8)
    return buf


def make_bags(root: Path, minutes: float, seed: int = 0) -> tuple[int, float]:
    """Write ``root/sqlite3`` and ``root/mcap``; returns (messages per bag, seconds the two writes took)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    rng = np.random.default_rng(seed)
    n = int(round(60.0 * minutes * RATE_HZ))
    t_ns = T0_NS + (np.arange(n) * (1e9 / RATE_HZ)).astype(np.int64)
    s = (t_ns - T0_NS) / 1e9
    theta = np.deg2rad(30.0) * np.sin(2 * np.pi * 0.2 * s)
    rate = np.deg2rad(30.0) * 2 * np.pi * 0.2 * np.cos(2 * np.pi * 0.2 * s) + rng.normal(0.0, 0.003, n)
    values = {"/imu/data": rate, "/joint_states": theta, "/tilt/pitch_deg": np.rad2deg(theta) + rng.normal(0, .05, n)}
    ts, tmpl = _templates()
    bufs = {topic: _payloads(raw, at, t_ns, values[topic]) for topic, (_, raw, at) in tmpl.items()}
    t0 = time.perf_counter()
    for storage, plugin in (("sqlite3", StoragePlugin.SQLITE3), ("mcap", StoragePlugin.MCAP)):
        path = root / storage
        shutil.rmtree(path, ignore_errors=True)
        with Writer(path, version=9, storage_plugin=plugin) as w:
            conns = {topic: w.add_connection(topic, msgtype, typestore=ts) for topic, (msgtype, _, _) in tmpl.items()}
            for i, t in enumerate(t_ns.tolist()):  # interleaved in time, as a recorder writes them
                for topic, conn in conns.items():
                    w.write(conn, t, bufs[topic][i].tobytes())
    return 3 * n, time.perf_counter() - t0


def _read(path: Path):
    t0 = time.perf_counter()
    chans = read_channels(path, SPEC).channels
    return time.perf_counter() - t0, chans


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--dir", default="/tmp/tiltlog-bench-bags")
    ap.add_argument("--regen", action="store_true")
    args = ap.parse_args(argv)
    root = Path(args.dir) / f"{args.minutes:g}min"
    if args.regen or not (root / "sqlite3" / "metadata.yaml").is_file() or not (root / "mcap" / "metadata.yaml").is_file():
        root.mkdir(parents=True, exist_ok=True)
        count, took = make_bags(root, args.minutes)
        print(f"wrote {count} messages per bag ({args.minutes:g} min at 1 kHz x 3 topics) in {took:.1f} s")
    sizes = {k: sum(f.stat().st_size for f in (root / k).iterdir()) / 1e6 for k in ("sqlite3", "mcap")}
    times: dict[str, list[float]] = {"sqlite3": [], "mcap": []}
    chans = {}
    for _ in range(args.runs):
        for k in ("mcap", "sqlite3"):
            dt, chans[k] = _read(root / k)
            times[k].append(dt)
    same = all(np.array_equal(chans["mcap"][c].values, chans["sqlite3"][c].values)
               and np.array_equal(chans["mcap"][c].t_s, chans["sqlite3"][c].t_s) for c in chans["mcap"])
    med = {k: statistics.median(v) for k, v in times.items()}
    n = sum(c.values.size for c in chans["mcap"].values())
    print(f"load average {os.getloadavg()[0]:.1f}; {n} samples read per bag")
    for k in ("mcap", "sqlite3"):
        print(f"{k:8s} {sizes[k]:8.1f} MB  median {med[k]:7.2f} s  (runs {', '.join(f'{x:.2f}' for x in times[k])})")
    pairs = sorted(b / a for a, b in zip(times["mcap"], times["sqlite3"]))
    print(f"sqlite3 / mcap = {med['sqlite3'] / med['mcap']:.2f} (medians), {statistics.median(pairs):.2f} (median of "
          f"the {len(pairs)} back-to-back pairs: {', '.join(f'{r:.2f}' for r in pairs)})  (target <= 2)   "
          f"identical channels: {same}")


if __name__ == "__main__":
    main()
