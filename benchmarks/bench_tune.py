"""Benchmark: ``tiltlog tune`` of every method on 10-minute, 100 Hz logs (targets: one log <= 30 s, three <= 60 s).

    python benchmarks/bench_tune.py [--runs 3] [--logs 1|3] [--json]

The logs are simulated once into /tmp (``swing`` seed 21; with ``--logs 3`` also ``fast`` seed 22
and ``one-direction`` seed 23: one rig, three motions, tuned together). Times are whole-process medians.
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
MORE = ((Path(tempfile.gettempdir()) / "tiltlog_bench_tune_10min_100hz_fast.csv", "fast", 22),
        (Path(tempfile.gettempdir()) / "tiltlog_bench_tune_10min_100hz_onedir.csv", "one-direction", 23))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--logs", type=int, choices=(1, 3), default=1)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    from tiltlog.simulate import RigConfig, simulate

    if not LOG.exists():
        simulate(RigConfig(profile="swing", duration_s=600.0, seed=21)).write(LOG, "csv")
    logs = [LOG]
    if args.logs == 3:
        for path, profile, seed in MORE:
            if not path.exists():
                simulate(RigConfig(profile=profile, duration_s=600.0, seed=seed)).write(path, "csv")
            logs.append(path)
    out = Path(tempfile.mkdtemp(prefix="tiltlog_bench_tune_")) / "params.toml"
    cmd = [sys.executable, "-m", "tiltlog.cli", "tune", *map(str, logs), "-o", str(out)]
    times, cpu = [], []
    for _ in range(args.runs):
        t0, c0 = time.perf_counter(), _child_cpu_s()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times.append(time.perf_counter() - t0)
        cpu.append(_child_cpu_s() - c0)
    med = statistics.median(times)
    cpu_med = statistics.median(cpu)
    target = 30 if args.logs == 1 else 60
    if args.json:
        print(json.dumps({"log_s": 600, "logs": args.logs, "rate_hz": 100, "tune_all_methods_s": round(med, 3),
                          "cpu_s": round(cpu_med, 3), "runs": times}))
    else:
        print(f"tiltlog tune (cf, kf, mkf, paper, horizon, model), {args.logs} x 10 min @ 100 Hz: {med:.2f} s "
              f"(median of {args.runs}; CPU {cpu_med:.2f} s, the figure to trust on a shared machine; "
              f"target <= {target} s)")


def _child_cpu_s() -> float:
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


if __name__ == "__main__":
    main()
