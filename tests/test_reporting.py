"""``report`` overlapped on two cores writes exactly what the serial path writes, and falls back cleanly.

The serial path (``TILTLOG_SERIAL=1``) is the reference: the parallel one (forked log reads, the
``model`` method in a child, figures drawn in children) must give byte-identical files, and so must
every fallback (no fork, a child that dies).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import tiltlog.parallel as parallel
import tiltlog.report.write as write
from tiltlog.analysis import analyse
from tiltlog.cli import cli
from tiltlog.io import load_log
from tiltlog.parallel import fork_enabled

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"
PARENT = os.getpid()

needs_fork = pytest.mark.skipif(not fork_enabled(), reason="forking is not available here")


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


@needs_fork
def test_parallel_report_writes_the_serial_files(logs, serial, tmp_path):
    report(tmp_path / "one", logs[0])
    report(tmp_path / "two", *logs)
    one, two = files(tmp_path / "one"), files(tmp_path / "two")
    assert one == serial[0]
    assert two == serial[1]
    assert {"delay.png", "gyro_drift.png", "bode.png", "comparison.png", "errors.png"} <= set(one)
    assert "fast.mcap_errors.png" in two and "swing.csv_bode.png" in two
    assert not [n for n in one if n.endswith(".tmp")]
    assert_no_children_left()


def test_report_without_fork_writes_the_serial_files(logs, serial, tmp_path, monkeypatch):
    def no_fork():
        raise OSError(11, "Resource temporarily unavailable")

    monkeypatch.setattr(parallel.os, "fork", no_fork)
    report(tmp_path, logs[0])
    assert files(tmp_path) == serial[0]


@needs_fork
def test_figure_children_that_die_are_drawn_here(logs, serial, tmp_path, monkeypatch):
    render = write.render_png

    def dies_in_children(fig, dpi=110):
        if os.getpid() != PARENT:
            os._exit(9)
        return render(fig, dpi)

    monkeypatch.setattr(write, "render_png", dies_in_children)
    report(tmp_path, logs[0])
    assert files(tmp_path) == serial[0]
    assert_no_children_left()


@needs_fork
def test_a_loader_or_model_child_that_dies_is_redone_here(logs, serial, tmp_path, monkeypatch):
    import tiltlog.analysis as analysis
    import tiltlog.io as io

    load, run_one = io.load_log, analysis.run_one

    def load_dies_in_child(*args, **kwargs):
        if os.getpid() != PARENT:
            os._exit(3)
        return load(*args, **kwargs)

    def run_one_dies_in_child(*args, **kwargs):
        if os.getpid() != PARENT:
            os._exit(4)
        return run_one(*args, **kwargs)

    monkeypatch.setattr(io, "load_log", load_dies_in_child)
    monkeypatch.setattr(analysis, "run_one", run_one_dies_in_child)
    report(tmp_path, logs[0])
    assert files(tmp_path) == serial[0]


def test_a_bad_log_is_a_one_line_error(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,tilt_deg,gyro_dps\n0,1,2\n0.01,abc,2\n")
    res = report(tmp_path / "out", bad, ok=False)
    assert res.exit_code == 2
    assert "tiltlog: error:" in res.stderr and "line 3" in res.stderr
    assert not (tmp_path / "out" / "report.md").exists()
    assert_no_children_left()


def test_model_in_the_background_gives_the_same_analysis(logs):
    log = load_log(logs[0])
    partial = []
    fg = analyse(log)
    bg = analyse(log, background=("model",), on_partial=partial.append)
    assert list(bg.results) == list(fg.results)
    for m, r in fg.results.items():
        np.testing.assert_array_equal(bg.results[m].estimate.theta_deg, r.estimate.theta_deg)
        assert bg.results[m].errors == r.errors and bg.results[m].bandwidth == r.bandwidth
    assert bg.recommended == fg.recommended
    assert len(partial) == 1 and list(partial[0].results) == ["tilt", "gyro"]
    assert partial[0].identified == fg.identified and partial[0].recommended == ""
