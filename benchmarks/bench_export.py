"""ns per step of the exported filters (compiled -O2), and the float export's error over a 10-minute log.

Usage::

    python benchmarks/bench_export.py [--methods paper,model] [--runs 7] [--json]

Inputs: the shipped ``sample_logs/fast.csv`` (100 Hz, 75 Hz tilt updates, a gyro clipping at
75 deg/s) with the parameters ``tiltlog identify`` finds on it -- ``model`` then runs every input
correction (clipped-peak rebuild, gyro lag, dynamic acceleration) on a moving-average sensor.
Each run steps the whole log 5 times; the median ns per step of ``--runs`` runs is reported, for
``double`` and ``float``. Then the float export against ``fuse`` (double) over a simulated
10-minute log (max |difference|, deg), for every exportable method.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from filters_sim import simulate  # noqa: E402
from tiltlog.analysis import fuse_log  # noqa: E402
from tiltlog.export import EXPORTABLE, export_filter, write_export  # noqa: E402
from tiltlog.io import load_log  # noqa: E402
from tiltlog.paramset import Identified, ParamSet  # noqa: E402
from tiltlog.sysid.identify import identify  # noqa: E402
from tiltlog.sysid.model import SensorModel  # noqa: E402

CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]


def compile_with(exported, where: Path, main: Path) -> Path:
    write_export(exported, where)
    exe = where / "bench"
    subprocess.run(["cc", *CFLAGS, f"-DREAL={exported.real}", "-I", str(where), str(where / "tiltlog_filter.c"),
                    str(main), "-o", str(exe), "-lm"], check=True)
    return exe


def lines(gyro, tilt, new) -> str:
    return "\n".join(f"{g!r} {t!r} {int(n)}" for g, t, n in zip(gyro.tolist(), tilt.tolist(), new))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", default="paper,model")
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    log = load_log(str(ROOT / "sample_logs" / "fast.csv"))
    ps = ParamSet(identified=Identified.from_identification(identify(log)), source="identify(fast.csv)")
    text = lines(log.gyro_dps, log.tilt_deg, log.tilt_new)
    out = {"timing_ns_per_step": {}, "float_max_err_deg_10min": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for method in args.methods.split(","):
            for single in (False, True):
                e = export_filter(ps, method, single=single)
                exe = compile_with(e, Path(tmp) / f"{method}_{e.real}", ROOT / "benchmarks" / "c" / "time_step.c")
                res = subprocess.run([str(exe), str(args.runs), "5"], input=text, capture_output=True, text=True,
                                     check=True)
                ns = [float(v) for v in res.stdout.split()]
                out["timing_ns_per_step"][f"{method}/{e.real}"] = {
                    "median_ns": statistics.median(ns), "min_ns": min(ns), "max_ns": max(ns),
                    "state_bytes": e.state_bytes, "ops_per_step": e.ops_per_step}
        # float vs double replay over 10 minutes (simulated rig: 75 Hz tilt, clipping gyro, moving average)
        sensor = SensorModel("moving_average", delay_s=0.2, window_s=0.6, accel_s2=0.004)
        sim, _ = simulate(seed=11, fs=100.0, duration_s=600.0, sensor=sensor, update_hz=75.0, amp_deg=20.0)
        sim = dataclasses.replace(sim, gyro_dps=np.clip(sim.gyro_dps, -30.0, 30.0))
        ident = {"sample_rate_hz": 100.0, "delay_s": sensor.delay_s, "group_delay_s": sensor.group_delay_s,
                 "gyro_lag_s": 0.008, "gyro_saturation_dps": 30.0, "model": sensor.to_dict()}
        ps10 = ParamSet.from_tables({"identified": ident}, source="sim.toml")
        text10 = lines(sim.gyro_dps, sim.tilt_deg, sim.tilt_new)
        for method in EXPORTABLE:
            est = fuse_log(sim, method=method, paramset=ps10).result.estimate.theta_deg
            e = export_filter(ps10, method, single=True)
            exe = compile_with(e, Path(tmp) / f"f10_{method}", ROOT / "tests" / "c" / "replay.c")
            res = subprocess.run([str(exe)], input=text10, capture_output=True, text=True, check=True)
            theta = np.array(res.stdout.split()[1:], dtype=float)
            out["float_max_err_deg_10min"][method] = float(np.max(np.abs(theta - est)))
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"exported filter, sample_logs/fast.csv inputs, cc -O2: ns per step (median of {args.runs} runs)")
    print("| method / type | median ns | min | max | state bytes | ops/step |")
    print("|---|---:|---:|---:|---:|---:|")
    for k, v in out["timing_ns_per_step"].items():
        print(f"| {k} | {v['median_ns']:.1f} | {v['min_ns']:.1f} | {v['max_ns']:.1f} | {v['state_bytes']} | {v['ops_per_step']} |")
    print("\nfloat export vs fuse (double), simulated 10-minute log: max |difference|, deg")
    print("| method | max error [deg] |")
    print("|---|---:|")
    for k, v in out["float_max_err_deg_10min"].items():
        print(f"| {k} | {v:.2e} |")


if __name__ == "__main__":
    main()
