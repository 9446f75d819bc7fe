"""Time every fusion method on a synthetic 1 h, 1 kHz log (3.6 M samples), in-process.

Usage::

    python benchmarks/bench_fuse.py [--json] [--repeat 3] [--seconds 3600] [--rate 1000] [--tilt-rate HZ]

Each method runs once to warm up, then ``--repeat`` times; the median is reported.
The log is built in memory (a swinging angle, a first-order lag of 0.5 s and 0.3 s
of pure delay, a biased and drifting gyro, the tilt new every sample unless
``--tilt-rate`` holds it).  ``model`` uses the true sensor model.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time

import numpy as np
from scipy.signal import lfilter

from tiltlog.filters import METHODS, default_params, run_method
from tiltlog.log import Log
from tiltlog.sysid.model import SensorModel


def synthetic_log(seconds: float, rate_hz: float, tilt_rate_hz: float | None, seed: int = 0):
    """A long synthetic log and its sensor model, built with array operations only."""
    rng = np.random.default_rng(seed)
    n = int(round(seconds * rate_hz))
    dt = 1.0 / rate_hz
    t = np.arange(n) * dt
    theta = 20 * np.sin(2 * np.pi * 0.15 * t) + 8 * np.sin(2 * np.pi * 0.7 * t + 1.0)
    omega = np.gradient(theta, dt)
    bias = 0.5 + np.cumsum(rng.standard_normal(n)) * 0.003 * math.sqrt(dt)
    gyro = omega + bias + rng.standard_normal(n) * 0.03 * math.sqrt(rate_hz)
    sensor = SensorModel("first_order", delay_s=0.3, tau_s=0.5)
    a = math.exp(-dt / sensor.tau_s)
    lag = lfilter([1 - a], [1, -a], theta, zi=[a * theta[0]])[0]
    N = int(round(sensor.delay_s * rate_hz))
    tilt = np.concatenate([np.full(N, lag[0]), lag[:-N]]) + rng.standard_normal(n) * 0.3
    tilt = np.round(tilt, 1)
    new = np.ones(n, bool)
    if tilt_rate_hz:
        new = np.zeros(n, bool)
        new[np.unique(np.floor(np.arange(0, seconds, 1 / tilt_rate_hz) * rate_hz).astype(int))] = True
        tilt = tilt[np.maximum.accumulate(np.where(new, np.arange(n), 0))]
    return Log.from_arrays(tilt, gyro, rate_hz, encoder_deg=theta, tilt_new=new), sensor


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="one JSON line per method")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=3600.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--tilt-rate", type=float, default=None, help="hold the tilt at this update rate (Hz)")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--A2", type=float, default=math.inf, help="A2_deg2 for mkf/paper")
    args = ap.parse_args(argv)
    log, sensor = synthetic_log(args.seconds, args.rate, args.tilt_rate)
    params = default_params(log, sensor=sensor)
    from dataclasses import replace
    params = replace(params, A2_deg2=args.A2)
    for m in args.methods.split(","):
        run_method(m, log, params, sensor=sensor)            # warm run
        times = []
        for _ in range(max(args.repeat, 1)):
            t0 = time.perf_counter()
            run_method(m, log, params, sensor=sensor)
            times.append(time.perf_counter() - t0)
        sec = statistics.median(times)
        rec = {"method": m, "samples": log.n_samples, "seconds": round(sec, 4),
               "samples_per_s": round(log.n_samples / sec)}
        if args.json:
            print(json.dumps(rec), flush=True)
        else:
            print(f"{m:8s} {log.n_samples:>9d} samples  {sec:8.4f} s  {rec['samples_per_s'] / 1e6:8.1f} M samples/s",
                  flush=True)


if __name__ == "__main__":
    main()
