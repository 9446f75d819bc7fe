"""Time every fusion method on a synthetic 1 h, 1 kHz log (3.6 M samples), in-process.

Usage::

    python benchmarks/bench_fuse.py [--json] [--repeat 3] [--seconds 3600] [--rate 1000] [--tilt-rate HZ]
                                    [--A2 DEG2] [--sensor first_order|second_order|moving_average]
                                    [--irregular]
    python benchmarks/bench_fuse.py --table [--repeat 5] [--malloc cli|default]

``--table`` times every method on two logs -- the tilt new at every sample (an accelerometer tilt
logged at full rate) and held at 75 Hz -- and prints one table of M samples/s (medians) per wall
second and per process-CPU second (the figure a loaded, shared machine does not inflate; equal to
the wall figure on an idle one for single-threaded BLAS) with the load average, for the issue notes.

Each method runs once to warm up, then ``--repeat`` times; the median is reported.
``--malloc cli`` (the default) sets the process's memory as ``tiltlog``'s command line does
(:func:`tiltlog.malloc.keep_freed_memory`, :func:`tiltlog.malloc.no_numpy_hugepages`); ``--malloc
default`` leaves glibc's and numpy's defaults.
The log is built in memory (a swinging angle, a sensor lag -- first order of 0.5 s by
default, ``--sensor`` picks a second-order (0.5 Hz, zeta 0.7) or a 0.6 s moving-average
one -- and 0.3 s of pure delay, a biased and drifting gyro, the tilt new every sample
unless ``--tilt-rate`` holds it).  ``model`` uses the true sensor model.
``--irregular`` makes the tilt-update mask realistic (75 Hz unless ``--tilt-rate``): +-1
sample clock jitter on 5 % of the updates, an update whose quantised value repeats the
previous one is not new, and a 2 s rest (no new value) every 10 minutes -- so the gaps
never settle into a pattern and the filters take their irregular-gap path.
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


SENSORS = {
    "first_order": SensorModel("first_order", delay_s=0.3, tau_s=0.5),
    "second_order": SensorModel("second_order", delay_s=0.3, f0_hz=0.5, zeta=0.7),
    "moving_average": SensorModel("moving_average", delay_s=0.3, window_s=0.6),
}


def _lag(kind: str, sensor: SensorModel, theta: np.ndarray, dt: float) -> np.ndarray:
    if kind == "first_order":
        a = math.exp(-dt / sensor.tau_s)
        return lfilter([1 - a], [1, -a], theta, zi=[a * theta[0]])[0]
    if kind == "second_order":
        from scipy.signal import bilinear, lfilter_zi
        w0 = 2 * math.pi * sensor.f0_hz
        b, a = bilinear([w0 ** 2], [1.0, 2 * sensor.zeta * w0, w0 ** 2], fs=1.0 / dt)
        return lfilter(b, a, theta, zi=lfilter_zi(b, a) * theta[0])[0]
    L = max(1, int(round(sensor.window_s / dt)))
    c = np.cumsum(np.concatenate([np.full(L, theta[0]), theta]))
    return (c[L:] - c[:-L]) / L


def synthetic_log(seconds: float, rate_hz: float, tilt_rate_hz: float | None, seed: int = 0,
                  sensor_kind: str = "first_order", irregular: bool = False):
    """A long synthetic log and its sensor model, built with array operations only."""
    rng = np.random.default_rng(seed)
    n = int(round(seconds * rate_hz))
    dt = 1.0 / rate_hz
    t = np.arange(n) * dt
    theta = 20 * np.sin(2 * np.pi * 0.15 * t) + 8 * np.sin(2 * np.pi * 0.7 * t + 1.0)
    omega = np.gradient(theta, dt)
    bias = 0.5 + np.cumsum(rng.standard_normal(n)) * 0.003 * math.sqrt(dt)
    gyro = omega + bias + rng.standard_normal(n) * 0.03 * math.sqrt(rate_hz)
    sensor = SENSORS[sensor_kind]
    lag = _lag(sensor_kind, sensor, theta, dt)
    N = int(round(sensor.delay_s * rate_hz))
    tilt = np.concatenate([np.full(N, lag[0]), lag[:-N]]) + rng.standard_normal(n) * 0.3
    tilt = np.round(tilt, 1)
    new = np.ones(n, bool)
    if irregular and not tilt_rate_hz:
        tilt_rate_hz = 75.0
    if tilt_rate_hz:
        idx = np.floor(np.arange(0, seconds, 1 / tilt_rate_hz) * rate_hz).astype(int)
        if irregular:
            idx = idx + rng.choice([-1, 0, 1], idx.size, p=[0.025, 0.95, 0.025])
            t_idx = idx / rate_hz
            idx = idx[(t_idx % 600.0 < 300.0) | (t_idx % 600.0 >= 302.0)]      # a 2 s rest every 10 min
        new = np.zeros(n, bool)
        new[np.unique(np.clip(idx, 0, n - 1))] = True
        new[0] = True
        tilt = tilt[np.maximum.accumulate(np.where(new, np.arange(n), 0))]
        if irregular:                                   # a repeated quantised value is not a new sample
            new[1:] &= tilt[1:] != tilt[:-1]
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
    ap.add_argument("--sensor", choices=sorted(SENSORS), default="first_order",
                    help="sensor lag of the synthetic log (and of the model method)")
    ap.add_argument("--irregular", action="store_true",
                    help="realistic, non-periodic tilt-update mask (jitter, repeated values, rests)")
    ap.add_argument("--table", action="store_true",
                    help="every method on an every-sample and a 75 Hz held-tilt log, one table")
    ap.add_argument("--malloc", choices=("cli", "default"), default="cli",
                    help="cli: memory settings as the tiltlog command has them; default: glibc's and numpy's")
    args = ap.parse_args(argv)
    if args.malloc == "cli":
        from tiltlog.malloc import keep_freed_memory, no_numpy_hugepages

        keep_freed_memory()
        no_numpy_hugepages()
    if args.table:
        table(args)
        return
    log, sensor = synthetic_log(args.seconds, args.rate, args.tilt_rate, sensor_kind=args.sensor,
                                irregular=args.irregular)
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
        rec = {"method": m, "sensor": args.sensor, "tilt_rate_hz": args.tilt_rate, "irregular": args.irregular,
               "A2_deg2": args.A2 if math.isfinite(args.A2) else None,
               "samples": log.n_samples, "seconds": round(sec, 4),
               "samples_per_s": round(log.n_samples / sec)}
        if args.json:
            print(json.dumps(rec), flush=True)
        else:
            print(f"{m:8s} {args.sensor:15s} {log.n_samples:>9d} samples  {sec:8.4f} s  {rec['samples_per_s'] / 1e6:8.1f} M samples/s",
                  flush=True)


def _median_time(m, log, params, sensor, repeat):
    """Median wall and process-CPU seconds of ``repeat`` warm runs (CPU: what a shared machine's load
    does not inflate, for a single-threaded run)."""
    run_method(m, log, params, sensor=sensor)            # warm run
    times, cpu = [], []
    for _ in range(max(repeat, 1)):
        c0, t0 = time.process_time(), time.perf_counter()
        run_method(m, log, params, sensor=sensor)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(times), statistics.median(cpu)


def table(args) -> None:
    """M samples/s of every method, tilt new every sample and held at 75 Hz (medians of ``--repeat``)."""
    import os

    cases = {"every sample": None, "held 75 Hz": 75.0}
    logs = {k: synthetic_log(args.seconds, args.rate, r, sensor_kind=args.sensor) for k, r in cases.items()}
    load0 = os.getloadavg()[0]
    rows, rows_cpu = {}, {}
    for m in args.methods.split(","):
        rows[m], rows_cpu[m] = {}, {}
        for k, (log, sensor) in logs.items():
            params = default_params(log, sensor=sensor)
            wall, cpu = _median_time(m, log, params, sensor, args.repeat)
            rows[m][k], rows_cpu[m][k] = log.n_samples / wall / 1e6, log.n_samples / cpu / 1e6
    load1 = os.getloadavg()[0]
    if args.json:
        print(json.dumps({"M_samples_per_s": rows, "M_samples_per_cpu_s": rows_cpu, "loadavg_1min": [load0, load1],
                          "repeat": args.repeat, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS"),
                          "malloc": args.malloc}))
        return
    n = next(iter(logs.values()))[0].n_samples
    print(f"{n} samples ({args.seconds:g} s at {args.rate:g} Hz), sensor {args.sensor}, median of {args.repeat}; "
          f"load average {load0:.1f} -> {load1:.1f}; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}; "
          f"malloc {args.malloc}")
    print(f"{'method':8s} " + " ".join(f"{k + ' wall':>18s} {k + ' CPU':>18s}" for k in cases)
          + "   (M samples/s: per wall second, per process-CPU second)")
    for m, r in rows.items():
        print(f"{m:8s} " + " ".join(f"{r[k]:18.1f} {rows_cpu[m][k]:18.1f}" for k in cases))


if __name__ == "__main__":
    main()
