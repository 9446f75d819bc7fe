"""Benchmark: ``tiltlog info`` on CSVs with very wide headers (linear in the header's width).

Usage::

    python benchmarks/bench_wide_csv.py [--columns 10000,20000,200000] [--rows 3000] [--runs 3]

Each file is 3000 rows of a 100 Hz swing (``t,tilt,gyro``) under a header of N columns (the
three channels, then ``c3 .. cN``): the rows are short, as in a file whose header was mangled,
so a parser that pads every row to the header's width costs rows x N. Prints the median wall
time and the CPU seconds of a ``tiltlog info`` process per width, and its exit status (0: the
channels were read; the last row is reported as truncated, since it has 3 of N fields).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

import numpy as np

__all__ = ["make_file", "main"]


def make_file(path: str, columns: int, rows: int) -> None:
    """Write the header of ``columns`` names over ``rows`` rows of three fields."""
    t = np.arange(rows) / 100.0
    tilt = 20.0 * np.sin(2 * np.pi * 0.3 * t)
    gyro = np.gradient(tilt, t)
    with open(path, "w") as f:
        f.write(",".join(["t", "tilt", "gyro"] + [f"c{i}" for i in range(3, columns)]) + "\n")
        f.writelines(f"{a:.2f},{b:.4f},{c:.4f}\n" for a, b, c in zip(t, tilt, gyro))


def run(path: str) -> tuple[float, float, int]:
    """Wall seconds, CPU seconds (user + system) and exit status of ``tiltlog info PATH``."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "tiltlog.cli", "info", path],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    return time.perf_counter() - t0, usage.ru_utime + usage.ru_stime, os.waitstatus_to_exitcode(status)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--columns", default="10000,20000,200000")
    ap.add_argument("--rows", type=int, default=3000)
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args(argv)
    print(f"load: {os.getloadavg()[0]:.2f}")
    print(f"{'columns':>8} {'wall s':>8} {'CPU s':>8} {'exit':>5}")
    for n in (int(c) for c in args.columns.split(",")):
        path = f"/tmp/tiltlog_bench_wide_{n}.csv"
        make_file(path, n, args.rows)
        got = [run(path) for _ in range(args.runs)]
        print(f"{n:>8} {statistics.median(g[0] for g in got):>8.2f} {statistics.median(g[1] for g in got):>8.2f} "
              f"{got[0][2]:>5}", flush=True)


if __name__ == "__main__":
    main()
