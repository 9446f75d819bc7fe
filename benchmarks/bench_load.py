"""Benchmark: loading a 1 h, 1 kHz, 5-column CSV log (3.6 M rows) against a bare ``pandas.read_csv``.

Usage::

    python benchmarks/bench_load.py [--rows 3600000] [--runs 5] [--file /tmp/tiltlog_bench_1h.csv]

The file is generated once (seeded) under /tmp and reused. Prints the median wall
time of ``--runs`` runs of each of:

* ``pandas.read_csv(path)``            -- the bare C-engine parse (the yardstick),
* ``tiltlog.io.read_channels(path)``   -- our reader (sniffing, checks, units, channels),
* ``tiltlog.io.load_log(path)``        -- reader + alignment onto the grid,

and the ratio of each to the bare parse.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
import pandas as pd

from tiltlog.io import load_log, read_channels
from tiltlog.io.writers import write_channels
from tiltlog.log import RawChannel

__all__ = ["make_file", "main"]


def make_file(path: str, rows: int, seed: int = 0) -> None:
    """Write a dense 1 kHz log of ``rows`` rows (time, tilt, gyro, encoder, truth) to ``path``."""
    rng = np.random.default_rng(seed)
    t = np.arange(rows) / 1000.0
    theta = 30.0 * np.sin(2 * np.pi * 0.2 * t) * np.exp(-t / 7200.0)
    gyro = np.round(np.gradient(theta, t) + 0.5 + rng.normal(0.0, 0.2, rows), 3)
    tilt = np.round(np.repeat(theta[::13], 13)[:rows], 1)  # a 77 Hz sensor held on the 1 kHz log
    enc = np.round(theta / 0.09) * 0.09
    chans = {"tilt": tilt, "gyro": gyro, "encoder": np.round(enc, 2), "truth": np.round(theta, 6)}
    write_channels(path, {k: RawChannel(k, t, v) for k, v in chans.items()}, "csv")


def _interleaved(fns: dict, runs: int) -> dict[str, float]:
    """Median wall time of each function; runs interleaved so that load from other
    processes on the machine hits every contender alike."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(runs):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=3_600_000)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--file", default="/tmp/tiltlog_bench_1h.csv")
    args = ap.parse_args(argv)
    if not os.path.exists(args.file) or sum(1 for _ in open(args.file, "rb")) != args.rows + 1:
        print(f"generating {args.file} ({args.rows} rows) ...", flush=True)
        make_file(args.file, args.rows)
    size_mb = os.path.getsize(args.file) / 1e6
    med = _interleaved({"bare": lambda: pd.read_csv(args.file), "ours": lambda: read_channels(args.file),
                        "full": lambda: load_log(args.file)}, args.runs)
    bare, ours, full = med["bare"], med["ours"], med["full"]
    print(f"file: {args.file}, {args.rows} rows, {size_mb:.0f} MB; median of {args.runs} runs")
    print(f"pandas.read_csv (bare) : {bare:.3f} s")
    print(f"read_channels          : {ours:.3f} s  (ratio {ours / bare:.2f})")
    print(f"load_log (with align)  : {full:.3f} s  (ratio {full / bare:.2f})")


if __name__ == "__main__":
    main()
