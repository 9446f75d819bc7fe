"""Benchmark: ``tiltlog tune`` of every method on a 10-minute, 100 Hz log (issue 6 target: < 30 s).

    python benchmarks/bench_tune.py [--runs 3] [--json]

The log is simulated once into /tmp (``swing`` rig, seed 21). Times are whole-process medians.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

LOG = Path(tempfile.gettempdir()) / "tiltlog_bench_tune_10min_100hz.csv"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if not LOG.exists():
        from tiltlog.simulate import RigConfig, simulate

        simulate(RigConfig(profile="swing", duration_s=600.0, seed=21)).write(LOG, "csv")
    out = Path(tempfile.mkdtemp(prefix="tiltlog_bench_tune_")) / "params.toml"
    cmd = [sys.executable, "-m", "tiltlog.cli", "tune", str(LOG), "-o", str(out)]
    times = []
    for _ in range(args.runs):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times.append(time.perf_counter() - t0)
    med = statistics.median(times)
    if args.json:
        print(json.dumps({"log_s": 600, "rate_hz": 100, "tune_all_methods_s": round(med, 3), "runs": times}))
    else:
        print(f"tiltlog tune (cf, kf, mkf, paper, horizon, model), 10 min @ 100 Hz: {med:.2f} s "
              f"(median of {args.runs}; target < 30 s)")


if __name__ == "__main__":
    main()
