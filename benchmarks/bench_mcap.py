"""Benchmark: loading a 10-minute ROS 2 MCAP log, vectorised CDR reader against the generic decoder.

Usage::

    python benchmarks/bench_mcap.py [--minutes 10] [--runs 3] [--generic-runs 3] [--file PATH] [--regen]

The log (seeded; Imu at 1 kHz, JointState at 1 kHz, Float64 tilt at 75 Hz, as
``tiltlog.io.writers.write_channels(path, channels, "ros2")`` writes them) is
generated once under /tmp and reused; the time ``write_channels`` took is printed
when it is generated. Then prints the median wall time of ``tiltlog.io.load_log``

* with the vectorised reader (``tiltlog.io.mcap.USE_FAST_CDR = True``, the default),
* with the generic ``mcap_ros2`` decoder for every message (``USE_FAST_CDR = False``),

as messages per second, their ratio, and whether both gave identical arrays. Runs are
interleaved so that load from other processes hits both alike.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

import tiltlog.io.mcap as mcap_reader
from tiltlog.io import load_log
from tiltlog.io.writers import write_channels
from tiltlog.log import RawChannel

__all__ = ["make_file", "main"]

RATES_HZ = {"gyro": 1000.0, "encoder": 1000.0, "tilt": 75.0}


def make_file(path: str, minutes: float, seed: int = 0) -> tuple[int, float]:
    """Write the ROS 2 log; returns (number of messages, seconds ``write_channels`` took)."""
    rng = np.random.default_rng(seed)
    dur_s = 60.0 * minutes
    chans = {}
    for name, rate in RATES_HZ.items():
        t = np.arange(int(round(dur_s * rate))) / rate
        theta = 30.0 * np.sin(2 * np.pi * 0.2 * t)
        if name == "gyro":
            v = 30.0 * 2 * np.pi * 0.2 * np.cos(2 * np.pi * 0.2 * t) + 0.5 + rng.normal(0.0, 0.2, t.size)
        elif name == "encoder":
            v = np.round(theta / 0.09) * 0.09
        else:
            v = np.round(theta + rng.normal(0.0, 0.05, t.size), 1)
        chans[name] = RawChannel(name, t, v)
    t0 = time.perf_counter()
    write_channels(path, chans, "ros2")
    return sum(c.t_s.size for c in chans.values()), time.perf_counter() - t0


def _load(fast: bool):
    mcap_reader.USE_FAST_CDR = fast
    try:
        return load_log(_load.path)
    finally:
        mcap_reader.USE_FAST_CDR = True


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--generic-runs", type=int, default=3)
    ap.add_argument("--file", default=None)
    ap.add_argument("--regen", action="store_true")
    args = ap.parse_args(argv)
    path = args.file or f"/tmp/tiltlog_bench_ros2_{args.minutes:g}min.mcap"
    n_msgs = sum(int(round(60.0 * args.minutes * r)) for r in RATES_HZ.values())
    if args.regen or not os.path.exists(path):
        print(f"generating {path} ...", flush=True)
        n_msgs, write_s = make_file(path, args.minutes)
        print(f"write_channels(..., 'ros2'): {write_s:.1f} s ({n_msgs / write_s:,.0f} messages/s)", flush=True)
    _load.path = path
    times: dict[bool, list[float]] = {True: [], False: []}
    logs = {}
    for i in range(max(args.runs, args.generic_runs)):
        for fast, runs in ((True, args.runs), (False, args.generic_runs)):
            if i < runs:
                t0 = time.perf_counter()
                logs[fast] = _load(fast)
                times[fast].append(time.perf_counter() - t0)
                print(f"  run {i + 1} {'vectorised' if fast else 'generic'}: {times[fast][-1]:.2f} s", flush=True)
    fast_s, gen_s = statistics.median(times[True]), statistics.median(times[False])
    a, b = logs[True], logs[False]
    same = all(np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True)
               for k in ("t_s", "tilt_deg", "gyro_dps", "encoder_deg"))
    size_mb = os.path.getsize(path) / 1e6
    print(f"file: {path}, {args.minutes:g} min, {n_msgs:,} messages, {size_mb:.0f} MB")
    print(f"load_log vectorised : {fast_s:7.2f} s  ({n_msgs / fast_s:12,.0f} messages/s; median of {args.runs})")
    print(f"load_log generic    : {gen_s:7.2f} s  ({n_msgs / gen_s:12,.0f} messages/s; median of {args.generic_runs})")
    print(f"ratio generic / vectorised: {gen_s / fast_s:.1f}; identical arrays: {same}")


if __name__ == "__main__":
    main()
