"""Benchmark: ``tiltlog report`` on a 1 h, 1 kHz CSV log against a bare ``pandas.read_csv`` process.

Target (issue 5): the whole report (all methods, all figures) within 10x the time a bare
``python -c`` process takes to ``pandas.read_csv`` the same file; a 10-minute log feels instant.

    python benchmarks/bench_report.py [--runs 3] [--json]

The logs are simulated once into /tmp (a 1 h, 1 kHz ``fast`` rig and a 10 min, 100 Hz ``swing``
rig) and reused. Each figure is the median of ``--runs`` whole-process runs, interleaved.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

LONG = Path(tempfile.gettempdir()) / "tiltlog_bench_report_1h_1khz.csv"
SHORT = Path(tempfile.gettempdir()) / "tiltlog_bench_report_10min_100hz.csv"


def make_logs() -> None:
    from tiltlog.simulate import RigConfig, simulate

    if not LONG.exists():
        print(f"simulating {LONG} (once) ...", file=sys.stderr)
        cfg = RigConfig(profile="fast", duration_s=3600.0, seed=11, gyro_rate_hz=1000.0, encoder_rate_hz=1000.0,
                        truth_rate_hz=1000.0, sim_rate_hz=4000.0)
        rec = simulate(cfg)
        channels = {k: v for k, v in rec.channels.items() if k != "truth"}
        from tiltlog.io.writers import write_channels

        write_channels(LONG, channels, "csv")
    if not SHORT.exists():
        rec = simulate(RigConfig(profile="swing", duration_s=600.0, seed=12))
        rec.write(SHORT, "csv")


def timed(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    make_logs()
    tiltlog = [sys.executable, "-m", "tiltlog.cli"]
    out = tempfile.mkdtemp(prefix="tiltlog_bench_report_")
    cases = {
        "read_csv_1h": [sys.executable, "-c", f"import pandas; pandas.read_csv({str(LONG)!r})"],
        "report_1h": [*tiltlog, "report", str(LONG), "-o", os.path.join(out, "long")],
        "report_10min": [*tiltlog, "report", str(SHORT), "-o", os.path.join(out, "short")],
    }
    times: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(args.runs):
        for name, cmd in cases.items():
            times[name].append(timed(cmd))
    med = {k: statistics.median(v) for k, v in times.items()}
    ratio = med["report_1h"] / med["read_csv_1h"]
    result = {
        "rows_1h": 3_600_000,
        "read_csv_1h_s": round(med["read_csv_1h"], 3),
        "report_1h_s": round(med["report_1h"], 3),
        "report_1h_over_read_csv": round(ratio, 2),
        "report_10min_s": round(med["report_10min"], 3),
        "runs": times,
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"bare pandas.read_csv process, 1 h @ 1 kHz: {med['read_csv_1h']:.2f} s (median of {args.runs})")
        print(f"tiltlog report, 1 h @ 1 kHz:              {med['report_1h']:.2f} s  -> {ratio:.1f}x (target <= 10x)")
        print(f"tiltlog report, 10 min @ 100 Hz:          {med['report_10min']:.2f} s")


if __name__ == "__main__":
    main()
