"""Kill ``tiltlog report`` at random moments and count mixed report directories and orphaned workers.

Issue 27 items 2 and 3, measured: a report directory holds the complete report of log A; a report
of log B into it is started and killed (SIGKILL, SIGTERM or SIGINT) at a random moment of its run
-- every other run at a random moment of its *writing* (a random 0-0.5 s after its staging
directory appears), where a directory written file by file would be left mixed.
Afterwards the directory must be *exactly* A's report or *exactly* B's (every file's bytes one
run's, nothing else but the user's file), and none of the killed run's figure workers may be left
alive. Every few runs a second report is started into the same directory while the first runs: it
must refuse (exit 2, naming the first run's pid) and the result must still be whole. The next run
after a kill must leave no staging directory or lock behind.

Usage::

    PYTHONPATH=$PWD python scripts/kill9_campaign.py --runs 12 --seed 1 [--signal KILL|TERM|INT|mixed]

Prints one line per run and a summary (runs, mixed directories, orphans, leftovers, refusals).
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CODE = "import sys; from tiltlog.cli import main; sys.argv[0] = 'tiltlog'; sys.exit(main())"
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
ENV.pop("TILTLOG_SERIAL", None)


def tiltlog(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", CODE, *args], env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL), **kw)


def children(pid: int) -> set[int]:
    out = set()
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            fields = stat[stat.rindex(")") + 2:].split()
            if int(fields[1]) == pid and fields[0] != "Z":
                out.add(int(entry))
    return out


def alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2:].split()[0] != "Z"


def snapshot(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()} if d.is_dir() else {}


def leftovers(d: Path) -> list[str]:
    return sorted(p.name for p in d.parent.iterdir() if p.name.startswith(f".{d.name}.")) + \
        sorted(p.name for p in d.iterdir() if p.name.startswith(".tiltlog")) if d.is_dir() else []


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=12)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--signal", default="mixed", choices=["KILL", "TERM", "INT", "mixed"])
    ap.add_argument("--duration-s", type=float, default=60.0, help="length of the simulated logs")
    ap.add_argument("--keep", action="store_true", help="keep the work directory")
    a = ap.parse_args()
    rng = random.Random(a.seed)
    work = Path(tempfile.mkdtemp(prefix="tiltlog-kill9-"))
    try:
        logs = {}
        for name, seed in (("A", 1), ("B", 2)):
            logs[name] = work / f"{name}.csv"
            subprocess.run([sys.executable, "-c", CODE, "simulate", "swing", "--duration-s", str(a.duration_s),
                            "--seed", str(seed), "-o", str(logs[name])], env=ENV, check=True, capture_output=True)
        refs = {}
        t_run = []
        for name in "AB":
            ref = work / f"ref_{name}"
            t = time.monotonic()
            p = tiltlog("report", str(logs["A"] if name == "A" else logs["B"]), "-o", str(ref))
            p.communicate()
            t_run.append(time.monotonic() - t)
            assert p.returncode == 0, name
            refs[name] = snapshot(ref)
        print(f"reference reports: {len(refs['A'])} and {len(refs['B'])} files, {t_run[0]:.1f} / {t_run[1]:.1f} s",
              flush=True)
        mixed = orphans = left = 0
        refusals = refusal_runs = 0
        target = work / "rep"
        signals = {"KILL": signal.SIGKILL, "TERM": signal.SIGTERM, "INT": signal.SIGINT}
        for run in range(a.runs):
            if target.exists():
                shutil.rmtree(target)
            shutil.copytree(work / "ref_A", target)
            (target / "notes.txt").write_text("the user's own file\n")
            sig = signals[a.signal] if a.signal != "mixed" else rng.choice(list(signals.values()))
            delay = rng.uniform(0.2, max(0.3, t_run[1] * 1.05))
            proc = tiltlog("report", str(logs["B"]), "-o", str(target))
            workers: set[int] = set()
            at_write = run % 2 == 1
            if at_write:
                delay = rng.uniform(0.0, 0.5)
            end = time.monotonic() + (3600 if at_write else delay)
            second = None
            while time.monotonic() < end and proc.poll() is None:
                if at_write and end > time.monotonic() + 1800 and any(work.glob(".rep.tiltlog-new-*")):
                    end = time.monotonic() + delay      # the writing has begun
                workers |= children(proc.pid)
                lock = work / ".rep.tiltlog-lock"   # the second run starts once the first holds the lock
                if second is None and run % 3 == 2 and lock.exists() and lock.read_text().strip() == str(proc.pid):
                    second = tiltlog("report", str(logs["A"]), "-o", str(target))
                time.sleep(0.01)
            finished = proc.poll() is not None
            if not finished:
                os.kill(proc.pid, sig)
            proc.communicate()
            refused = ""
            if second is not None:
                refusal_runs += 1
                _, err = second.communicate()
                if second.returncode == 2 and f"(pid {proc.pid})" in err:
                    refusals += 1
                    refused = " second run refused"
                else:
                    refused = f" second run exit {second.returncode}"
            time.sleep(0.5)
            left_alive = {p for p in workers if alive(p)}
            orphans += len(left_alive)
            got = {k: v for k, v in snapshot(target).items() if k != "notes.txt"}
            notes_ok = (target / "notes.txt").is_file() and (target / "notes.txt").read_text() == "the user's own file\n"
            which = "A" if got == refs["A"] else "B" if got == refs["B"] else "MIXED"
            if which == "MIXED" or not notes_ok:
                mixed += 1
            # the next run cleans what this one left: staging directories, the lock file
            before_next = leftovers(target)
            nxt = tiltlog("report", str(logs["B"]), "-o", str(target))
            nxt.communicate()
            after_next = leftovers(target)
            ok_next = nxt.returncode == 0 and snapshot(target).keys() - {"notes.txt"} == refs["B"].keys()
            if after_next or not ok_next:
                left += 1
            when = f"{delay:5.2f} s into writing" if at_write else f"{delay:5.2f} s"
            print(f"run {run + 1:2d}: {signal.Signals(sig).name if not finished else 'finished'} at {when} -> "
                  f"{which}{'' if notes_ok else ' (notes.txt lost!)'}, workers seen {len(workers)}, alive after "
                  f"{len(left_alive)}, left by the kill {len(before_next)}, after the next run {len(after_next)}"
                  f"{refused}", flush=True)
        print(f"summary: runs {a.runs}, mixed directories {mixed}, orphaned workers {orphans}, "
              f"leftovers after the next run {left}, concurrent second runs refused {refusals} of {refusal_runs}")
        return 0 if mixed == orphans == left == 0 and refusals == refusal_runs else 1
    finally:
        if a.keep:
            print(f"work directory kept: {work}")
        else:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
