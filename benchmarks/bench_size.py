"""Benchmark: the size table -- CPU seconds and peak RSS per command, CSV against JSON MCAP, 10 min and 1 h.

Usage::

    python benchmarks/bench_size.py [--minutes 10,60] [--formats csv,mcap] [--commands info,identify,fuse,report]
                                    [--dir /tmp] [--regen] [--markdown]

Each log is the rig simulator's ``swing`` at 1 kHz (gyro, encoder, truth at 1 kHz; the tilt sensor
at 75 Hz polled at 1 kHz; ``--sim-rate-hz 4000``), written by ``tiltlog simulate`` once per length
as CSV and as JSON MCAP (what ``simulate`` writes without ``--ros2``) -- the simulate runs are
measured too. Then every command runs once per log as its own process; printed per run: the CPU
seconds (user + system of the process and the workers it waited for), its peak RSS, the wall time,
and, for MCAP, the ratio to the same command on the CSV. The load average is printed before and
after (the machine may be shared: CPU seconds are the figure to compare, wall time is not).
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["main", "measure"]

SIM = ["swing", "--gyro-rate-hz", "1000", "--encoder-rate-hz", "1000", "--truth-rate-hz", "1000",
       "--sim-rate-hz", "4000"]
COMMANDS = {"info": ["info"], "identify": ["identify"], "fuse": ["fuse", "--method", "paper"],
            "report": ["report"]}


def measure(args: list[str]) -> tuple[float, float, float, int]:
    """CPU seconds, peak RSS in MB, wall seconds and exit status of ``tiltlog ARGS`` as a process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "tiltlog.cli", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    err = proc.stderr.read().decode(errors="replace").strip().splitlines() if proc.stderr else []
    proc.stderr.close()
    code = os.waitstatus_to_exitcode(status)
    if code != 0:
        print(f"  ! exit {code}: {err[-1] if err else ''}", file=sys.stderr)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, usage.ru_maxrss / 1024.0, wall, code


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", default="10,60")
    ap.add_argument("--formats", default="csv,mcap")
    ap.add_argument("--commands", default=",".join(COMMANDS))
    ap.add_argument("--dir", default=tempfile.gettempdir())
    ap.add_argument("--regen", action="store_true")
    args = ap.parse_args(argv)
    print(f"load before: {' '.join(f'{x:.1f}' for x in os.getloadavg())}", flush=True)
    rows = []
    for minutes in (float(m) for m in args.minutes.split(",")):
        csv_cpu: dict[str, tuple[float, float]] = {}
        for fmt in args.formats.split(","):
            path = Path(args.dir) / f"tiltlog_bench_size_{minutes:g}min.{fmt}"
            if args.regen or not path.exists():
                got = measure(["simulate", *SIM, "--duration-s", str(60 * minutes), "-o", str(path)])
                rows.append((f"{minutes:g} min", fmt, "simulate", *got, ""))
                print(rows[-1], flush=True)
            for name in args.commands.split(","):
                extra = ["-o", str(Path(args.dir) / f"tiltlog_bench_size_report_{fmt}")] if name == "report" else []
                cpu, rss, wall, code = measure([*COMMANDS[name], str(path), *extra])
                ratio = ""
                if fmt == "csv":
                    csv_cpu[name] = (cpu, rss)
                elif name in csv_cpu:
                    ratio = f"{cpu / csv_cpu[name][0]:.2f}x CPU, {rss / csv_cpu[name][1]:.2f}x RSS"
                rows.append((f"{minutes:g} min", fmt, name, cpu, rss, wall, code, ratio))
                print(rows[-1], flush=True)
    print(f"load after: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print("\n| log | format | command | CPU s | peak RSS MB | wall s | exit | MCAP / CSV |")
    print("|---|---|---|---:|---:|---:|---:|---|")
    for log, fmt, name, cpu, rss, wall, code, ratio in rows:
        print(f"| {log} | {fmt} | {name} | {cpu:.1f} | {rss:.0f} | {wall:.1f} | {code} | {ratio} |")


if __name__ == "__main__":
    main()
