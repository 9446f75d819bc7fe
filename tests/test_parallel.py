"""ForkedCall: a call computed in a forked child, its result piped back -- or computed here when that fails.

Every test asserts on the value delivered and on where it was computed (``forked``, ``fallback``).
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

import tiltlog.parallel as parallel
from tiltlog.errors import LogFormatError
from tiltlog.parallel import ForkedCall, fork_enabled

PARENT = os.getpid()

needs_fork = pytest.mark.skipif(not fork_enabled(), reason="forking is not available here")


def where() -> str:
    return "parent" if os.getpid() == PARENT else "child"


def arrays(n: int):
    rng = np.random.default_rng(3)
    return {"where": where(), "x": rng.normal(size=n), "mask": rng.random(n) > 0.5, "nested": [np.arange(5), None]}


@needs_fork
def test_value_with_arrays_comes_back_from_the_child():
    call = ForkedCall(arrays, 300_000)  # 2.4 MB out of band: more than one pipe buffer
    assert call.forked
    got = call.result()
    want = arrays(300_000)
    assert got["where"] == "child" and call.fallback is None
    np.testing.assert_array_equal(got["x"], want["x"])
    np.testing.assert_array_equal(got["mask"], want["mask"])
    assert got["x"].dtype == np.float64 and got["mask"].dtype == bool and got["x"].flags.writeable
    np.testing.assert_array_equal(got["nested"][0], np.arange(5))
    assert got["nested"][1] is None
    assert call.result() is got  # computed once


@needs_fork
@pytest.mark.parametrize("path", ["shared memory", "pipe"])
def test_big_arrays_by_either_path_behave_as_own_memory(path, monkeypatch):
    if path == "pipe":
        monkeypatch.setattr(parallel, "_SHM_MIN_BYTES", 1 << 62)
    got = ForkedCall(arrays, 1_000_000).result()  # 8 MB
    np.testing.assert_array_equal(got["x"], arrays(1_000_000)["x"])
    assert got["x"].flags.writeable and got["x"].flags.aligned
    before = got["x"].copy()

    def scribble():
        got["x"][:] = 0.0  # in a child forked later: its copy only
        return float(got["x"].sum())

    assert ForkedCall(scribble).result() == 0.0
    np.testing.assert_array_equal(got["x"], before)
    got["x"][0] = 42.0  # and the parent may write its own
    assert got["x"][0] == 42.0


def raise_in_child():
    if where() == "child":
        raise LogFormatError("bad line 3 (from the child)")
    return "parent"


@needs_fork
def test_a_tiltlog_error_in_the_child_is_raised_here():
    call = ForkedCall(raise_in_child)
    with pytest.raises(LogFormatError, match="from the child"):
        call.result()


def crash_in_child(how: str):
    if where() == "child":
        if how == "exit":
            os._exit(7)
        if how == "bug":
            raise ZeroDivisionError("a bug")
        if how == "unpicklable":
            return lambda: None
    return "computed in the parent"


@needs_fork
@pytest.mark.parametrize("how", ["exit", "bug", "unpicklable"])
def test_a_failed_child_falls_back_to_the_parent(how):
    call = ForkedCall(crash_in_child, how)
    assert call.forked
    assert call.result() == "computed in the parent"
    assert call.fallback is not None and "child failed" in call.fallback


def test_serial_when_disabled(monkeypatch):
    monkeypatch.setenv("TILTLOG_SERIAL", "1")
    assert not fork_enabled()
    call = ForkedCall(where)
    assert not call.forked and call.fallback == "forking is off here"
    assert call.result() == "parent"


def test_serial_when_fork_fails(monkeypatch):
    def no_fork():
        raise OSError(11, "Resource temporarily unavailable")

    monkeypatch.setattr(parallel.os, "fork", no_fork)
    call = ForkedCall(where)
    assert not call.forked and call.fallback.startswith("fork failed")
    assert call.result() == "parent"


def sleep_then(value):
    time.sleep(30)
    return value


@needs_fork
def test_cancel_stops_and_reaps_the_child():
    call = ForkedCall(sleep_then, 1)
    pid = call._pid
    t0 = time.perf_counter()
    call.cancel()
    assert time.perf_counter() - t0 < 5
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)  # already reaped: no zombie left behind


@needs_fork
def test_nice_child():
    call = ForkedCall(os.nice, 0, nice=5)
    assert call.result() >= os.nice(0) + 5 or call.result() == 19


def test_serial_under_a_one_cpu_quota(monkeypatch):
    monkeypatch.setattr(parallel, "_cgroup_quota_cpus", lambda: 1)  # a container allowed one CPU
    assert parallel._usable_cpus() == 1 and not fork_enabled()
    assert not ForkedCall(where).forked
