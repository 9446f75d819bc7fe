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


@pytest.mark.slow
def test_report_without_a_pool_writes_the_serial_files_and_says_so(logs, serial, tmp_path, monkeypatch):
    monkeypatch.setattr(parallel, "usable_cpus", lambda: 1)
    res = report(tmp_path, logs[0])
    assert files(tmp_path) == serial[0]
    assert "tiltlog: warning: figures drawn in this process (1 usable CPU)" in res.stderr


@pytest.mark.slow
def test_serial_when_asked_says_nothing(logs, serial, tmp_path, monkeypatch):
    monkeypatch.setenv("TILTLOG_SERIAL", "1")
    res = report(tmp_path, logs[0])
    assert files(tmp_path) == serial[0]
    assert "drawn in this process" not in res.stderr


@pytest.mark.slow
@needs_pool
def test_figure_workers_that_die_are_drawn_here(logs, serial, tmp_path, monkeypatch):
    render = write.render_figure

    def dies_in_children(fig, fmt="png", dpi=110):
        if os.getpid() != PARENT:
            os._exit(9)
        return render(fig, fmt, dpi)

    monkeypatch.setattr(write, "render_figure", dies_in_children)
    res = report(tmp_path / "one", logs[0])
    assert files(tmp_path / "one") == serial[0]
    assert "figures drawn in this process (a figure worker died)" in res.stderr
    assert_no_children_left()
    res = report(tmp_path / "two", *logs)          # every log's figures drawn here, said once
    assert files(tmp_path / "two") == serial[1]
    assert res.stderr.count("figures drawn in this process") == 1
    assert_no_children_left()


def test_a_bad_log_is_a_one_line_error(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,tilt_deg,gyro_dps\n0,1,2\n0.01,abc,2\n")
    res = report(tmp_path / "out", bad, ok=False)
    assert res.exit_code == 2
    assert "tiltlog: error:" in res.stderr and "line 3" in res.stderr
    assert not (tmp_path / "out" / "report.md").exists()
    assert_no_children_left()
