"""Issue 27 item 3: a worker never outlives its parent -- SIGKILL, SIGTERM or SIGINT of the parent (a real
subprocess) and its workers' pids are gone."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tiltlog.parallel import parallel_unavailable

ROOT = Path(__file__).resolve().parent.parent
needs_pool = pytest.mark.skipif(parallel_unavailable() is not None or not Path("/proc/self/stat").exists(),
                                reason="no worker pool here, or no /proc to find the workers")

PARENT = """
import os, sys, time
from tiltlog.parallel import terminate_pool, worker_pool
pool, why = worker_pool(2)
assert pool is not None, why
futs = [pool.submit(time.sleep, 600) for _ in range(2)]   # both workers busy: neither is idle
time.sleep(0.5)
print("ready", flush=True)
try:
    time.sleep(600)
except KeyboardInterrupt:       # what report does on Ctrl-C: the running figures are not waited for
    terminate_pool(pool)
    sys.exit(130)
"""


def children(pid: int) -> set[int]:
    """The pids whose parent is ``pid`` (from /proc)."""
    out = set()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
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


def wait_gone(pids: set[int], timeout_s: float = 5.0) -> set[int]:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        left = {p for p in pids if alive(p)}
        if not left:
            return set()
        time.sleep(0.05)
    return {p for p in pids if alive(p)}


def start(code: str, *args: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    env.pop("TILTLOG_SERIAL", None)
    # SIGINT as in a terminal (a shell's background job inherits it ignored, and so would the child)
    return subprocess.Popen([sys.executable, "-c", code, *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


@needs_pool
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_workers_die_with_their_parent(sig):
    proc = start(PARENT)
    try:
        assert proc.stdout.readline().strip() == "ready", proc.stderr.read()
        workers = children(proc.pid)
        assert len(workers) == 2 and all(alive(p) for p in workers)
        os.kill(proc.pid, sig)
        proc.wait(timeout=20)
        assert wait_gone(workers) == set()
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()


@needs_pool
@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_a_killed_report_leaves_no_figure_worker(tmp_path, sig):
    from cli_run import run

    run("simulate", "swing", "--duration-s", "120", "--seed", "2", "-o", tmp_path / "swing.csv")
    code = "import sys; from tiltlog.cli import main; sys.argv[0] = 'tiltlog'; sys.exit(main())"
    proc = start(code, "report", str(tmp_path / "swing.csv"), "-o", str(tmp_path / "rep"))
    try:
        workers: set[int] = set()
        end = time.monotonic() + 60
        while len(workers) < 2 and time.monotonic() < end and proc.poll() is None:
            workers |= children(proc.pid)
            time.sleep(0.02)
        assert len(workers) >= 1, "the report's workers never started"
        os.kill(proc.pid, sig)
        proc.wait(timeout=20)
        assert wait_gone(workers) == set()
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
