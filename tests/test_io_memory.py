"""A grid that would not fit in memory is refused before its arrays exist (io/memory.py)."""

from pathlib import Path

import pytest

import tiltlog.io.memory as memory
from tiltlog.errors import GridTooLarge
from tiltlog.io import load_log

from cli_run import run

SWING = Path(__file__).resolve().parent.parent / "sample_logs" / "swing.csv"


def test_the_estimate_and_the_fix_are_named():
    with pytest.raises(GridTooLarge) as err:
        memory.check_grid_fits(60_000_000, 100_000.0, "log.csv", available=8_000_000_000)
    msg = str(err.value)
    assert "log.csv: 60,000,000 samples at 100000 Hz over 600 s would need ~15.4 GB of memory" in msg
    assert "8 GB is available; choose a lower --rate (at most ~5.21e+04 Hz fits)" in msg
    memory.check_grid_fits(60_000_000, 100_000.0, available=10**12)  # fits: nothing said


def test_the_machine_says_what_is_available():
    got = memory.available_bytes()
    assert got is None or got > 0


def test_an_absurd_rate_is_refused_up_front(monkeypatch):
    monkeypatch.setattr(memory, "available_bytes", lambda: 20_000_000)  # 20 MB free
    load_log(SWING)  # the gyro's own rate fits
    with pytest.raises(GridTooLarge, match=r"at 100000 Hz .* but 0\.02 GB is available"):
        load_log(SWING, rate_hz=100_000.0)
    res = run("fuse", SWING, "--method", "paper", "--rate", "100000", ok=False)
    assert res.exit_code == 2 and "would need ~" in res.stderr and len(res.stderr.strip().splitlines()) == 1
