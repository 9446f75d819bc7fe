"""``tiltlog survey`` on a simulated bench: logs per minute at --jobs 1 / 2 and on a Dask LocalCluster, peak memory,
and whether the planted out-of-family units are named (and no other).

The population: ``--n`` units (default 200) of one rig, 60 s swings at 100 Hz (``tiltlog.simulate``, its physics
at 1 kHz instead of 2.4 kHz to make the population in minutes), each unit its own seed and its own small spread
(pure delay sd 5 ms, moving-average window sd 10 ms, gyro bias sd 0.3 deg/s, tilt noise sd 0.01 deg), and four
planted units out of family:

- unit 17: a slow sensor, pure delay 0.32 s (the family: 0.20 s);
- unit 88: a gyro reading 0.85 of the rate (its scale factor off by 15 %);
- unit 142: a gyro bias of 6 deg/s (the family: 0.5 +- 0.3);
- unit 170: a noisy tilt sensor (0.6 deg noise, the family: 0.1 deg).

Each run is a fresh ``tiltlog survey`` process into a fresh directory (nothing reused). Memory is polled (psutil,
every 0.1 s): the survey process's own RSS (at a quarter, half and all of the logs: flat in the number of logs) and
the whole process tree's. Dask: a ``LocalCluster`` of 2 worker processes x 1 thread started before the timed run
(its start-up is said apart); the survey then runs with ``--scheduler`` against it.

    PYTHONPATH=. python benchmarks/bench_survey.py            # 200 logs, all three runs
    PYTHONPATH=. python benchmarks/bench_survey.py --n 60 --runs jobs1,jobs2
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

PLANTED = {17: {"tilt_delay_s": 0.32}, 88: {"gyro_scale_v_per_dps": 0.02667 * 0.85},
           142: {"gyro_bias_dps": 6.0}, 170: {"tilt_noise_deg": 0.6}}
PLANTED_FIGURE = {17: "delay_s", 88: "gyro_scale", 142: "gyro_bias_dps", 170: "tilt_noise_deg"}


def unit_config(i: int) -> dict:
    import numpy as np

    rng = np.random.default_rng(1000 + i)
    cfg = {"profile": "swing", "duration_s": 60.0, "seed": 5000 + i, "sim_rate_hz": 1000.0,
           "tilt_delay_s": float(0.2 + 0.005 * rng.standard_normal()),
           "tilt_window_s": float(0.6 + 0.01 * rng.standard_normal()),
           "gyro_bias_dps": float(0.5 + 0.3 * rng.standard_normal()),
           "tilt_noise_deg": float(abs(0.1 + 0.01 * rng.standard_normal()))}
    cfg.update(PLANTED.get(i, {}))
    return cfg


def _make(args: tuple[int, str]) -> str:
    i, d = args
    from tiltlog.simulate import RigConfig, simulate

    path = Path(d) / f"unit{i:04d}.csv"
    if not path.exists():
        tmp = path.with_suffix(".tmp.csv")
        simulate(RigConfig(**unit_config(i))).write(tmp, "csv")
        os.replace(tmp, path)
    return str(path)


def population(n: int, d: Path) -> list[str]:
    d.mkdir(parents=True, exist_ok=True)
    t = time.perf_counter()
    with ProcessPoolExecutor(2) as pool:
        paths = list(pool.map(_make, [(i, str(d)) for i in range(n)]))
    print(f"population: {n} logs in {d} ({time.perf_counter() - t:.0f} s to make or find)", flush=True)
    return paths


def _tree_rss(proc) -> tuple[int, int]:
    import psutil

    try:
        own = proc.memory_info().rss
        kids = sum(c.memory_info().rss for c in proc.children(recursive=True))
    except psutil.Error:
        return 0, 0
    return own, own + kids


def run_survey(paths: list[str], out: Path, extra: list[str]) -> dict:
    import psutil

    shutil.rmtree(out, ignore_errors=True)
    cmd = [sys.executable, "-c", "import sys; from tiltlog.cli import main; sys.argv[0] = 'tiltlog'; sys.exit(main())",
           "survey", *paths, "-o", str(out), *extra]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    proc = psutil.Process(p.pid)
    peak_own = peak_tree = 0
    at: dict[str, int] = {}
    store = out / "survey.jsonl"
    n = len(paths)
    while p.poll() is None:
        own, tree = _tree_rss(proc)
        peak_own, peak_tree = max(peak_own, own), max(peak_tree, tree)
        done = len(store.read_bytes().splitlines()) if store.exists() else 0
        for frac in ("1/4", "1/2", "1/1"):
            a, b = map(int, frac.split("/"))
            if frac not in at and done * b >= n * a:
                at[frac] = own
        time.sleep(0.1)
    wall = time.perf_counter() - t0
    stdout = p.stdout.read().decode()
    res = json.loads((out / "survey.json").read_text())
    return {"wall_s": wall, "peak_own_mb": peak_own / 2**20, "peak_tree_mb": peak_tree / 2**20,
            "own_at_mb": {k: v / 2**20 for k, v in at.items()}, "result": res, "stdout": stdout, "rc": p.returncode}


def judge(res: dict, paths: list[str]) -> tuple[bool, str]:
    named = {(o["log"], o["figure"]) for o in res["out_of_family"]}
    logs = {o["log"] for o in res["out_of_family"]}
    want = {paths[i] for i in PLANTED if i < len(paths)}
    missing = [f"unit {i} ({PLANTED_FIGURE[i]})" for i in PLANTED
               if i < len(paths) and (paths[i], PLANTED_FIGURE[i]) not in named]
    extra = sorted(Path(p).name for p in logs - want)
    ok = not missing and not extra
    return ok, (f"planted named: {len(want) - len(missing)}/{len(want)}" + (f" (missing {missing})" if missing else "")
                + f"; others named: {len(extra)}" + (f" {extra}" if extra else ""))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--dir", type=Path, default=Path("/tmp/tiltlog-bench-survey"))
    ap.add_argument("--runs", default="jobs1,jobs2,dask")
    a = ap.parse_args()
    paths = population(a.n, a.dir / "logs")
    print(f"load before: {os.getloadavg()[0]:.1f}", flush=True)
    rows = {}
    for name in a.runs.split(","):
        out = a.dir / f"out-{name}"
        if name == "dask":
            from distributed import LocalCluster

            t = time.perf_counter()
            with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
                start = time.perf_counter() - t
                r = run_survey(paths, out, ["--scheduler", c.scheduler_address])
            r["cluster_start_s"] = start
        else:
            r = run_survey(paths, out, ["--jobs", name.removeprefix("jobs")])
        r["judged"] = judge(r["result"], paths)
        rows[name] = r
        print(f"{name}: {r['wall_s']:.1f} s, {60 * a.n / r['wall_s']:.1f} logs/min, rc {r['rc']}, "
              f"own peak {r['peak_own_mb']:.0f} MB, tree peak {r['peak_tree_mb']:.0f} MB; {r['judged'][1]}", flush=True)
    print(f"load after: {os.getloadavg()[0]:.1f}\n")
    print("| run | wall (s) | logs/min | vs --jobs 1 | survey process RSS at 1/4, 1/2, all (MB) | tree peak (MB) "
          "| out of family |")
    print("|---|---:|---:|---:|---|---:|---|")
    base = rows.get("jobs1", {}).get("wall_s")
    for name, r in rows.items():
        at = ", ".join(f"{r['own_at_mb'].get(k, float('nan')):.0f}" for k in ("1/4", "1/2", "1/1"))
        sp = f"{base / r['wall_s']:.2f}x" if base else "–"
        print(f"| {name} | {r['wall_s']:.1f} | {60 * a.n / r['wall_s']:.1f} | {sp} | {at} | {r['peak_tree_mb']:.0f} "
              f"| {r['judged'][1]} |")
    if "dask" in rows and "jobs2" in rows:
        over = rows["dask"]["wall_s"] / rows["jobs2"]["wall_s"] - 1
        print(f"\nDask LocalCluster (2 x 1 thread) against --jobs 2: {over:+.1%} "
              f"(cluster start-up {rows['dask']['cluster_start_s']:.1f} s, not counted)")


if __name__ == "__main__":
    main()
