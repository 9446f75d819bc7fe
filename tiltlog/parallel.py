"""A standard process pool for commands that want a second core, with BLAS limited in its workers.

The domain (reading, identification, filters, drawing one figure) runs sequentially; a command
that has independent pure calls hands them to :func:`worker_pool`'s
:class:`concurrent.futures.ProcessPoolExecutor` (``fork`` start method: the workers start with the
parent's memory, so a call's inputs need not be pickled -- only its result comes back).

Each worker first limits the BLAS / OpenMP thread pools it inherited to one thread
(:func:`limit_blas_threads`): a forked child keeps the parent's thread-pool size, and on two cores
two children with two BLAS threads each oversubscribe the machine.

A worker never outlives its parent: on Linux it asks the kernel for ``SIGKILL`` when the parent
dies (``prctl(PR_SET_PDEATHSIG)``), and on every system a watchdog thread in it sees the parent go
(its parent pid changes when it is re-parented) and ends it -- so a ``report`` killed by ``kill
-9``, ``SIGTERM`` or ``SIGINT`` leaves no figure worker behind. Workers ignore ``SIGINT`` (a Ctrl-C
reaches the whole process group): the parent decides, and its pool shuts them down.

The pool is used on Linux-like systems with at least two usable CPUs (the affinity mask, capped by a
cgroup CPU quota). Elsewhere (macOS: ``fork`` without ``exec`` is unsafe there; Windows: no
``fork``; one CPU) :func:`worker_pool` says why it is not, and the caller runs the calls itself.
``TILTLOG_SERIAL=1`` in the environment asks for that (no reason is then reported).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Callable

__all__ = ["worker_pool", "parallel_unavailable", "limit_blas_threads", "limit_command_blas", "usable_cpus",
           "die_with_parent", "terminate_pool"]

_BLAS_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS")


def usable_cpus() -> int:
    """CPUs this process may run on: its affinity, capped by a cgroup CPU quota (containers)."""
    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        n = os.cpu_count() or 1
    quota = _cgroup_quota_cpus()
    return n if quota is None else min(n, quota)


def _cgroup_quota_cpus() -> int | None:
    """The CPU quota of this (container's) cgroup, rounded up to whole CPUs; None when there is none."""
    try:
        with open("/sys/fs/cgroup/cpu.max") as f:  # cgroup v2: "max 100000" or "200000 100000"
            quota, period = f.read().split()[:2]
        return None if quota == "max" else max(1, -(-int(quota) // int(period)))
    except (OSError, ValueError):
        pass
    try:  # cgroup v1: a quota of -1 is none
        with open("/sys/fs/cgroup/cpu/cpu.cfs_quota_us") as fq, open("/sys/fs/cgroup/cpu/cpu.cfs_period_us") as fp:
            quota_us, period_us = int(fq.read()), int(fp.read())
        return None if quota_us <= 0 else max(1, -(-quota_us // period_us))
    except (OSError, ValueError):
        return None


def serial_requested() -> bool:
    """``TILTLOG_SERIAL`` is set (to anything but ``0``)."""
    return os.environ.get("TILTLOG_SERIAL", "") not in ("", "0")


def parallel_unavailable() -> str | None:
    """Why no worker pool can be used here (``"TILTLOG_SERIAL=1"`` when asked), or None when it can."""
    if serial_requested():
        return "TILTLOG_SERIAL=1"
    if sys.platform == "darwin" or sys.platform.startswith("win") or not hasattr(os, "fork"):
        return f"no safe fork on {sys.platform}"
    if "fork" not in multiprocessing.get_all_start_methods():
        return "no fork start method"
    n = usable_cpus()
    if n < 2:
        return f"{n} usable CPU"
    return None


def limit_blas_threads(n: int = 1) -> str:
    """Limit the BLAS / OpenMP thread pools of this process to ``n`` threads; says how.

    The libraries already loaded are limited at run time (:mod:`threadpoolctl`); the environment
    variables are set too, for libraries loaded later and for child processes.
    """
    for var in _BLAS_ENV:
        os.environ[var] = str(n)
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=n)
    return "threadpoolctl"


def limit_command_blas() -> bool:
    """One BLAS / OpenMP thread in a command's own process, unless the user set a thread variable.

    tiltlog's array work is element-wise or skinny (a few states by the log's samples,
    :func:`tiltlog.filters._linear.skinny_matmul`); its BLAS calls are small least-squares problems
    that a second thread does not speed up. But an idle OpenBLAS thread spins after every call, and
    on two cores it spins against the figure workers. Measured on the 1 h, 1 kHz logs
    (``benchmarks/bench_fuse.py --table``): the same wall time with one thread as with two, and per
    CPU-second ``kf`` 13.2 -> 21.7, ``model`` 8.3 -> 12.2 M samples; ``tiltlog report`` on the
    held-tilt log ~0.8 CPU-seconds less, the same wall time on an idle machine and 6.5 -> 6.1 s with
    two other jobs running.
    A process setting, like :func:`tiltlog.malloc.keep_freed_memory`: only :func:`tiltlog.cli.main`
    calls it. Returns True when it limited, False when a variable was set (then that is obeyed).
    """
    if any(os.environ.get(var) for var in _BLAS_ENV):
        return False
    limit_blas_threads(1)
    return True


_PR_SET_PDEATHSIG = 1
WATCHDOG_PERIOD_S = 0.25


def _pdeathsig() -> bool:
    """Linux: SIGKILL this process when its parent dies (``prctl(PR_SET_PDEATHSIG)``); False elsewhere."""
    if not sys.platform.startswith("linux"):
        return False
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch(parent_pid: int, period_s: float) -> None:
    while os.getppid() == parent_pid:
        time.sleep(period_s)
    os._exit(1)  # re-parented: the parent is gone (no cleanup to do in a figure worker)


def die_with_parent(parent_pid: int, period_s: float = WATCHDOG_PERIOD_S) -> str:
    """Make this (forked) process end when ``parent_pid`` does; says how.

    ``PR_SET_PDEATHSIG`` on Linux (at once, whatever killed the parent), and a daemon thread that
    watches the parent pid every ``period_s`` seconds everywhere (it also covers the instant
    between the fork and the ``prctl``: a parent already gone ends this process at once).
    """
    how = "pdeathsig+watchdog" if _pdeathsig() else "watchdog"
    if os.getppid() != parent_pid:
        os._exit(1)
    threading.Thread(target=_watch, args=(parent_pid, period_s), name="tiltlog-parent-watchdog", daemon=True).start()
    return how


def terminate_pool(pool: ProcessPoolExecutor) -> None:
    """Stop ``pool`` now: pending calls cancelled, running ones killed with their workers (an interrupt).

    :meth:`~concurrent.futures.Executor.shutdown` waits for the running calls; on Ctrl-C the user
    should not wait for a figure. Python 3.14's ``kill_workers`` where there is one, else the
    executor's own process table (a private attribute, read only here).
    """
    kill = getattr(pool, "kill_workers", None)
    if kill is not None:
        kill()
        pool.shutdown(wait=False, cancel_futures=True)
        return
    procs = list((getattr(pool, "_processes", None) or {}).values())   # shutdown() forgets them
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        try:
            proc.kill()
        except (OSError, ValueError, AttributeError):
            pass
    for proc in procs:
        try:
            proc.join(timeout=5)
        except (OSError, ValueError, AttributeError, AssertionError):
            pass


def _init_worker(parent_pid: int, nice: int, prepare: Callable[[], None] | None) -> None:
    die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the group: the parent shuts the pool
    if nice:            # first: the rest (imports) already yields to the parent
        os.nice(nice)
    limit_blas_threads(1)
    if prepare is not None:
        prepare()


def worker_pool(max_workers: int, nice: int = 0,
                prepare: Callable[[], None] | None = None) -> tuple[ProcessPoolExecutor | None, str | None]:
    """``(pool, None)``: a fork-context pool of at most ``max_workers`` (capped at the usable CPUs)
    whose workers die with this process (:func:`die_with_parent`), ignore SIGINT, limit BLAS to one thread, add ``nice`` to their niceness and call ``prepare()``
    (imports, say) as they start; or ``(None, why)``.

    ``why`` is None when ``TILTLOG_SERIAL=1`` asked for no pool, else the reason to tell the user.
    The workers are forked when work is first submitted: they see the parent's memory as it is then.
    """
    why = parallel_unavailable()
    if why is not None:
        return None, (None if serial_requested() else why)
    workers = max(1, min(int(max_workers), usable_cpus()))
    try:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("fork"),
                                   initializer=_init_worker, initargs=(os.getpid(), nice, prepare))
    except (OSError, ValueError) as exc:
        return None, f"no worker pool ({exc})"
    return pool, None
