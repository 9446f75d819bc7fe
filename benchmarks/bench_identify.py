"""Benchmark: identify() on a 1 h log at 1 kHz (target < 5 s). Median of a few runs.

    /tmp/venv/bin/python benchmarks/bench_identify.py [--runs 3] [--minutes 60] [--rate 1000]

The log is simulated with tests/sysid_sim.py (CMPS10-like moving average held at 75 Hz); the
simulation time is not counted.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from sysid_sim import simulate_log  # noqa: E402
from tiltlog.sysid.identify import identify  # noqa: E402
from tiltlog.sysid.model import SensorModel  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    args = ap.parse_args()
    truth_model = SensorModel("moving_average", delay_s=0.02, window_s=0.6)
    t0 = time.perf_counter()
    log, truth = simulate_log(
        1, truth_model, rate_hz=args.rate, duration_s=60.0 * args.minutes, tilt_update_hz=75.0, jitter=0.3
    )
    print(f"simulated {log.n_samples} samples at {args.rate:g} Hz in {time.perf_counter() - t0:.1f} s")
    times = []
    for _ in range(args.runs):
        t0 = time.perf_counter()
        ident = identify(log)
        times.append(time.perf_counter() - t0)
    fs = log.sample_rate_hz
    print(
        f"identify: median {statistics.median(times):.2f} s over {args.runs} runs "
        f"({', '.join(f'{t:.2f}' for t in times)}); target < 5 s"
    )
    print(
        f"  truth {truth.model.kind} delay {truth.delay_samples:.1f} samples, group {truth.group_delay_samples:.1f}; "
        f"found {ident.model.kind} delay {ident.delay_s * fs:.1f}, group {ident.group_delay_s * fs:.1f}, "
        f"bandwidth {ident.bandwidth_hz:.3f} Hz (true {truth.model.bandwidth_hz:.3f})"
    )


if __name__ == "__main__":
    main()
