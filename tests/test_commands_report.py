"""``report`` with its figures drawn in a worker pool writes exactly what the serial path writes, and falls back
cleanly (saying so on stderr).

The serial path (``TILTLOG_SERIAL=1``) is the reference: the parallel one (figures drawn by pool workers)
must give byte-identical files, and so must every fallback (no pool possible, a worker that dies).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

import tiltlog.parallel as parallel
import tiltlog.render.write as write
from tiltlog.cli import cli
from tiltlog.parallel import parallel_unavailable

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"
PARENT = os.getpid()

needs_pool = pytest.mark.skipif(parallel_unavailable() is not None, reason="no worker pool here (one CPU or no fork)")


def report(out: Path, *logs: Path, ok: bool = True):
    res = CliRunner().invoke(cli, ["report", *map(str, logs), "-o", str(out)], catch_exceptions=False)
    if ok:
        assert res.exit_code == 0, res.output + res.stderr
    return res


def files(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())}


def assert_no_children_left():
    with pytest.raises(ChildProcessError):
        os.waitpid(-1, os.WNOHANG)


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    for name in ("swing.csv", "fast.mcap"):
        shutil.copy(SAMPLES / name, d / name)
    return d / "swing.csv", d / "fast.mcap"


@pytest.fixture(scope="module")
def serial(logs, tmp_path_factory):
    """The serial reports: of one log, and of both (figure names prefixed)."""
    mp = pytest.MonkeyPatch()
    mp.setenv("TILTLOG_SERIAL", "1")
    try:
        one, two = tmp_path_factory.mktemp("serial_one"), tmp_path_factory.mktemp("serial_two")
        report(one, logs[0])
        report(two, *logs)
    finally:
        mp.undo()
    return files(one), files(two)


@needs_pool
def test_parallel_report_writes_the_serial_files(logs, serial, tmp_path, monkeypatch):
    pids = tmp_path / "pids"
    render = write.render_figure

    def recording(fig, fmt="png", dpi=110):        # inherited by the forked workers
        with open(pids, "a") as f:
            f.write(f"{os.getpid()}\n")
        return render(fig, fmt, dpi)

    monkeypatch.setattr(write, "render_figure", recording)
    res = report(tmp_path / "one", logs[0])
    report(tmp_path / "two", *logs)
    one, two = files(tmp_path / "one"), files(tmp_path / "two")
    assert one == serial[0]
    assert two == serial[1]
    assert {"delay.png", "gyro_drift.png", "bode.png", "comparison.png", "errors.png"} <= set(one)
    assert "fast.mcap_errors.png" in two and "swing.csv_bode.png" in two
    assert not [n for n in one if n.endswith(".tmp")]
    drawn_by = [int(x) for x in pids.read_text().split()]
    n_figures = sum(1 for d in (one, two) for name in d if name.endswith(".png"))
    assert len(drawn_by) == n_figures               # every figure drawn once
    assert PARENT not in drawn_by                   # ... and all of them in workers
    assert "drawn in this process" not in res.stderr
    assert_no_children_left()


def test_report_without_a_pool_writes_the_serial_files_and_says_so(logs, serial, tmp_path, monkeypatch):
    monkeypatch.setattr(parallel, "usable_cpus", lambda: 1)
    res = report(tmp_path, logs[0])
    assert files(tmp_path) == serial[0]
    assert "tiltlog: warning: figures drawn in this process (1 usable CPU)" in res.stderr


def test_serial_when_asked_says_nothing(logs, serial, tmp_path, monkeypatch):
    monkeypatch.setenv("TILTLOG_SERIAL", "1")
    res = report(tmp_path, logs[0])
    assert files(tmp_path) == serial[0]
    assert "drawn in this process" not in res.stderr


@needs_pool
def test_figure_workers_that_die_are_drawn_here(logs, serial, tmp_path, monkeypatch):
    render = write.render_figure

    def dies_in_children(fig, fmt="png", dpi=110):
        if os.getpid() != PARENT:
            os._exit(9)
        return render(fig, fmt, dpi)

    monkeypatch.setattr(write, "render_figure", dies_in_children)
    res = report(tmp_path, logs[0])
    assert files(tmp_path) == serial[0]
    assert "figures drawn in this process (a figure worker died)" in res.stderr
    assert_no_children_left()


def test_a_bad_log_is_a_one_line_error(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,tilt_deg,gyro_dps\n0,1,2\n0.01,abc,2\n")
    res = report(tmp_path / "out", bad, ok=False)
    assert res.exit_code == 2
    assert "tiltlog: error:" in res.stderr and "line 3" in res.stderr
    assert not (tmp_path / "out" / "report.md").exists()
    assert_no_children_left()


@needs_pool
def test_logs_are_read_by_a_loader_worker_with_the_same_files(logs, serial, tmp_path, monkeypatch):
    import tiltlog.api as api

    pids = tmp_path / "read_by"
    load = api.load

    def recording(path, **kw):                     # inherited by the forked loader
        with open(pids, "a") as f:
            f.write(f"{os.getpid()}\n")
        return load(path, **kw)

    monkeypatch.setattr(api, "load", recording)
    res = report(tmp_path / "two", *logs)
    assert files(tmp_path / "two") == serial[1]
    read_by = [int(x) for x in pids.read_text().split()]
    assert len(read_by) == 2 and PARENT not in read_by
    assert "read in this process" not in res.stderr
    assert_no_children_left()


@needs_pool
def test_a_loader_worker_that_dies_is_replaced_by_reading_here(logs, serial, tmp_path, monkeypatch):
    import tiltlog.api as api

    load = api.load

    def dies_in_children(path, **kw):
        if os.getpid() != PARENT:
            os._exit(9)
        return load(path, **kw)

    monkeypatch.setattr(api, "load", dies_in_children)
    res = report(tmp_path, logs[0])
    assert files(tmp_path) == serial[0]
    assert "tiltlog: warning: logs read in this process (a loader worker died)" in res.stderr
    assert_no_children_left()


@needs_pool
def test_any_other_failure_in_the_loader_is_met_here(logs, serial, tmp_path, monkeypatch):
    """Not a TiltlogError in the worker: this process reads the log itself (and would raise what it raises)."""
    import tiltlog.api as api

    load = api.load

    def fails_in_children(path, **kw):
        if os.getpid() != PARENT:
            raise RuntimeError("only in the worker")
        return load(path, **kw)

    monkeypatch.setattr(api, "load", fails_in_children)
    res = report(tmp_path, logs[0])
    assert files(tmp_path) == serial[0]
    assert "only in the worker" not in res.stderr
    assert_no_children_left()
