"""The worker pool of :mod:`tiltlog.parallel`: work really runs in forked children, BLAS is limited there,
and the pool is refused (with a reason) where it cannot or must not be used."""

from __future__ import annotations

import os

import numpy as np
import pytest

import tiltlog.parallel as parallel
from tiltlog.parallel import limit_blas_threads, limit_command_blas, parallel_unavailable, worker_pool

PARENT = os.getpid()
BIG = np.random.default_rng(3).normal(size=500_000)   # set before the fork: the workers inherit it

needs_pool = pytest.mark.skipif(parallel_unavailable() is not None, reason="no worker pool here (one CPU or no fork)")


def in_worker(i):
    """Where this ran, what it saw of the parent's memory, and its BLAS / niceness settings."""
    from threadpoolctl import threadpool_info

    blas = sorted({p["num_threads"] for p in threadpool_info()})
    return os.getpid(), float(BIG[i]), os.environ.get("OMP_NUM_THREADS"), blas, os.nice(0)


@needs_pool
def test_work_runs_in_children_that_see_the_parent_memory_with_blas_limited(monkeypatch):
    for var in parallel._BLAS_ENV:  # not what tests/conftest.py sets: "1" below is the workers' own doing
        monkeypatch.setenv(var, "7")
    pool, why = worker_pool(2, nice=3)
    assert why is None and pool is not None
    with pool:
        got = list(pool.map(in_worker, [0, 1, 2, 3]))
    pids = {g[0] for g in got}
    assert PARENT not in pids and 1 <= len(pids) <= 2
    assert [g[1] for g in got] == [float(BIG[i]) for i in range(4)]
    assert all(g[2] == "1" for g in got)
    for g in got:
        assert g[3] == [1]                       # threadpoolctl reports one thread in every pool
        assert g[4] >= os.nice(0) + 3 or g[4] == 19


@needs_pool
def test_an_exception_in_a_worker_is_raised_here():
    pool, _ = worker_pool(1)
    with pool:
        fut = pool.submit(int, "not a number")
        with pytest.raises(ValueError, match="not a number"):
            fut.result()


def test_serial_when_asked_gives_no_pool_and_no_reason(monkeypatch):
    monkeypatch.setenv("TILTLOG_SERIAL", "1")
    assert parallel_unavailable() == "TILTLOG_SERIAL=1"
    assert worker_pool(2) == (None, None)


def test_one_cpu_quota_gives_no_pool_and_says_why(monkeypatch):
    monkeypatch.delenv("TILTLOG_SERIAL", raising=False)
    monkeypatch.setattr(parallel, "_cgroup_quota_cpus", lambda: 1)  # a container allowed one CPU
    assert parallel.usable_cpus() == 1
    pool, why = worker_pool(2)
    assert pool is None and why == "1 usable CPU"


def test_no_fork_on_macos(monkeypatch):
    monkeypatch.delenv("TILTLOG_SERIAL", raising=False)
    monkeypatch.setattr(parallel.sys, "platform", "darwin")
    assert worker_pool(2) == (None, "no safe fork on darwin")


def test_limit_blas_threads_here(monkeypatch):
    for var in parallel._BLAS_ENV:
        monkeypatch.setenv(var, "7")
    from threadpoolctl import threadpool_info, threadpool_limits

    with threadpool_limits(limits=None):      # restore this process's pools afterwards
        how = limit_blas_threads(1)
        assert how == "threadpoolctl"
        assert all(p["num_threads"] == 1 for p in threadpool_info())
    assert all(os.environ[v] == "1" for v in parallel._BLAS_ENV)


def test_the_command_process_takes_one_blas_thread_unless_told_otherwise(monkeypatch):
    from threadpoolctl import threadpool_info, threadpool_limits

    with threadpool_limits(limits=None):      # restore this process's pools afterwards
        threadpool_limits(limits=2)
        monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")   # the user's choice is obeyed
        for var in set(parallel._BLAS_ENV) - {"OPENBLAS_NUM_THREADS"}:
            monkeypatch.delenv(var, raising=False)
        assert limit_command_blas() is False
        assert os.environ["OPENBLAS_NUM_THREADS"] == "2" and "OMP_NUM_THREADS" not in os.environ
        assert {p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"} == {2}
        monkeypatch.delenv("OPENBLAS_NUM_THREADS")
        assert limit_command_blas() is True
        assert all(p["num_threads"] == 1 for p in threadpool_info())
        assert all(os.environ[v] == "1" for v in parallel._BLAS_ENV)
