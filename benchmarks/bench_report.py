"""Benchmark: ``tiltlog report`` on 1 h, 1 kHz CSV logs against a bare ``pandas.read_csv`` process.

Targets (issues 5, 15): the whole report (all methods, all figures) within 10x the time a bare
``python -c`` process takes to ``pandas.read_csv`` the same file when the tilt is new at every
sample, within 8x when it is held at 75 Hz -- in the default environment (no ``OMP_NUM_THREADS``)
and with ``OMP_NUM_THREADS=1``.

    python benchmarks/bench_report.py [--runs 5] [--json] [--short] [--blas2]

The two 1 h logs are written once into the temp directory (from ``bench_fuse.synthetic_log``) and
reused, and the tiltlog being timed is byte-compiled first (:func:`byte_compile_tiltlog`);
``--short`` adds a 10 min, 100 Hz ``swing`` rig log. Each figure is the median of ``--runs``
whole-process runs, every case interleaved; the load average before and after is printed (the
machine may be shared). ``--blas2`` adds both reports with ``OPENBLAS_NUM_THREADS=2``: the command's
own process keeps two BLAS threads, as it did before :func:`tiltlog.parallel.limit_command_blas`
(the figure workers still use one).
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

#: 1 h at 1 kHz, the tilt held at 75 Hz (a magnetometer/inclinometer tilt polled in the gyro loop).
HELD = Path(tempfile.gettempdir()) / "tiltlog_bench_report_1h_1khz_held75.csv"
SHORT = Path(tempfile.gettempdir()) / "tiltlog_bench_report_10min_100hz.csv"
#: 1 h at 1 kHz with an accelerometer-style tilt: a new tilt value at every sample.
EVERY = Path(tempfile.gettempdir()) / "tiltlog_bench_report_1h_1khz_every.csv"


def _write_synthetic(path: Path, tilt_rate_hz: float | None, seed: int) -> None:
    """A 1 h, 1 kHz log from :func:`bench_fuse.synthetic_log` (array operations only: seconds, not the
    rig simulator's many minutes), written as CSV: tilt, gyro and encoder on the 1 kHz clock."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_fuse import synthetic_log

    from tiltlog.io.writers import write_channels
    from tiltlog.log import RawChannel

    log, _ = synthetic_log(3600.0, 1000.0, tilt_rate_hz, seed=seed)
    t = log.t_s
    write_channels(path, {"tilt": RawChannel("tilt", t, log.tilt_deg), "gyro": RawChannel("gyro", t, log.gyro_dps),
                          "encoder": RawChannel("encoder", t, log.encoder_deg)}, "csv")


def make_logs() -> None:
    from tiltlog.simulate import RigConfig, simulate

    for path, rate, seed in ((EVERY, None, 13), (HELD, 75.0, 14)):
        if not path.exists():
            print(f"writing {path} (once) ...", file=sys.stderr)
            _write_synthetic(path, rate, seed)
    if not SHORT.exists():
        rec = simulate(RigConfig(profile="swing", duration_s=600.0, seed=12))
        rec.write(SHORT, "csv")


def timed(cmd: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    return time.perf_counter() - t0


def environments() -> dict[str, dict[str, str]]:
    """``default``: the caller's environment without any BLAS / OpenMP thread variable (what users have);
    ``omp1``: the same with ``OMP_NUM_THREADS=1``."""
    base = {k: v for k, v in os.environ.items()
            if k not in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "TILTLOG_SERIAL")}
    return {"default": base, "omp1": {**base, "OMP_NUM_THREADS": "1"}}


def byte_compile_tiltlog() -> None:
    """Byte-compile the tiltlog package being timed, as ``pip install`` does (``compileall``).

    Run from a source tree with ``PYTHONDONTWRITEBYTECODE=1`` (this machine's setting) every report
    would compile tiltlog's ~110 modules again, about 0.2 s a run that no installed copy pays;
    the bare ``read_csv`` process imports an installed, compiled pandas.
    """
    import compileall

    import tiltlog

    compileall.compile_dir(str(Path(tiltlog.__file__).parent), quiet=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--short", action="store_true", help="also time the 10 min, 100 Hz rig log")
    ap.add_argument("--blas2", action="store_true",
                    help="also both reports with OPENBLAS_NUM_THREADS=2 (the command process keeps two BLAS threads)")
    args = ap.parse_args()
    make_logs()
    byte_compile_tiltlog()
    tiltlog = [sys.executable, "-m", "tiltlog.cli"]
    out = tempfile.mkdtemp(prefix="tiltlog_bench_report_")
    envs = environments()
    cases: dict[str, tuple[list[str], dict[str, str]]] = {}
    for log_name, path in (("every", EVERY), ("held75", HELD)):
        cases[f"read_csv_{log_name}"] = ([sys.executable, "-c", f"import pandas; pandas.read_csv({str(path)!r})"],
                                         envs["default"])
        for env_name, env in envs.items():
            cases[f"report_{log_name}_{env_name}"] = (
                [*tiltlog, "report", str(path), "-o", os.path.join(out, f"{log_name}_{env_name}")], env)
    if args.blas2:
        for log_name, path in (("every", EVERY), ("held75", HELD)):
            cases[f"report_{log_name}_blas2"] = (
                [*tiltlog, "report", str(path), "-o", os.path.join(out, f"{log_name}_blas2")],
                {**envs["default"], "OPENBLAS_NUM_THREADS": "2"})
    if args.short:
        cases["report_10min_default"] = ([*tiltlog, "report", str(SHORT), "-o", os.path.join(out, "short")],
                                         envs["default"])
    load_before = os.getloadavg()
    times: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(args.runs):
        for name, (cmd, env) in cases.items():          # interleaved: the load hits every case alike
            times[name].append(timed(cmd, env))
    load_after = os.getloadavg()
    med = {k: statistics.median(v) for k, v in times.items()}
    result = {"runs": args.runs, "loadavg_before": load_before, "loadavg_after": load_after,
              "median_s": {k: round(v, 3) for k, v in med.items()}, "ratio": {}, "times": times}
    for log_name in ("every", "held75"):
        for env_name in envs:
            key = f"report_{log_name}_{env_name}"
            result["ratio"][key] = round(med[key] / med[f"read_csv_{log_name}"], 2)
    if args.json:
        print(json.dumps(result))
        return
    print(f"load average before {load_before[0]:.1f}, after {load_after[0]:.1f} (1 min); median of {args.runs} runs")
    print(f"{'log (1 h, 1 kHz)':18s} {'read_csv s':>10s} {'report s (default)':>19s} {'ratio':>6s} "
          f"{'report s (OMP=1)':>17s} {'ratio':>6s}")
    for log_name, target in (("every", 10), ("held75", 8)):
        rc = med[f"read_csv_{log_name}"]
        d, o = med[f"report_{log_name}_default"], med[f"report_{log_name}_omp1"]
        print(f"{log_name:18s} {rc:10.2f} {d:19.2f} {d / rc:6.1f} {o:17.2f} {o / rc:6.1f}   (target <= {target}x)")
    if args.blas2:
        for log_name in ("every", "held75"):
            s = med[f"report_{log_name}_blas2"]
            print(f"{log_name}, OPENBLAS_NUM_THREADS=2 (two BLAS threads in the command process): {s:.2f} s "
                  f"({s / med[f'read_csv_{log_name}']:.1f}x)")
    if args.short:
        print(f"10 min @ 100 Hz rig log, default environment: {med['report_10min_default']:.2f} s")


if __name__ == "__main__":
    main()
