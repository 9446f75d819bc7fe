"""atomic_write, write_estimate, params.toml round trip."""

import math

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader

from tiltlog.errors import LogFormatError, ParamsError
from tiltlog.io.atomic import atomic_write
from tiltlog.io.params_file import read_params, write_params
from tiltlog.io.writers import write_channels, write_estimate
from tiltlog.log import RawChannel


def test_atomic_write_leaves_nothing_on_exception(tmp_path):
    p = tmp_path / "out.csv"
    with pytest.raises(RuntimeError):
        with atomic_write(p) as f:
            f.write("half")
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
    p.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_write(p, "wb") as f:
            f.write(b"new")
            raise RuntimeError("boom")
    assert p.read_text() == "old" and list(tmp_path.iterdir()) == [p]
    with atomic_write(p) as f:
        f.write("new")
    assert p.read_text() == "new" and (p.stat().st_mode & 0o777) != 0o600


def test_writer_failure_leaves_nothing(tmp_path):
    bad = {"gyro": RawChannel("gyro", np.array([-1.0, 0.0]), np.zeros(2))}
    with pytest.raises(ValueError, match="must not be negative"):
        write_channels(tmp_path / "x.mcap", bad, "mcap")
    assert list(tmp_path.iterdir()) == []


def test_write_estimate_csv_and_mcap(tmp_path):
    t = np.arange(5) / 500
    theta = np.array([0.1, 0.2, 0.30000000000000004, -1e-17, 5.0])
    bias = np.full(5, 0.25)
    write_estimate(tmp_path / "e.csv", t, theta, bias)
    df = pd.read_csv(tmp_path / "e.csv")
    assert list(df.columns) == ["t", "theta_deg", "bias_dps"]
    np.testing.assert_array_equal(df["theta_deg"].to_numpy(), theta)
    write_estimate(tmp_path / "e.mcap", t, theta)
    with open(tmp_path / "e.mcap", "rb") as f:
        msgs = list(make_reader(f).iter_messages())
    assert [m[1].topic for m in msgs] == ["/estimate"] * 5
    assert [m[2].log_time for m in msgs] == [0, 2_000_000, 4_000_000, 6_000_000, 8_000_000]
    with pytest.raises(LogFormatError, match="use .csv or .mcap"):
        write_estimate(tmp_path / "e.txt", t, theta)


def test_params_round_trip(tmp_path):
    tables = {
        "identified": {"delay_s": 0.6000000000000001, "delay_samples": 300, "ok": True, "note": 'say "hi"\n',
                       "lag_hz": math.inf, "neg": -math.inf, "model": {"kind": "first_order", "cutoff_hz": 0.16}},
        "kalman": {"q_angle": 1e-9, "spaced key": 2.5},
    }
    p = tmp_path / "params.toml"
    write_params(p, tables)
    back = read_params(p)
    assert back == tables
    assert "[identified.model]" in p.read_text()
    assert type(back["identified"]["delay_samples"]) is int


def test_params_errors(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[a]\nx = = 1\n")
    with pytest.raises(ParamsError, match=r"bad\.toml: not valid TOML: .*line 2"):
        read_params(p)
    p.write_text("x = 1\n")
    with pytest.raises(ParamsError, match="outside any"):
        read_params(p)
    with pytest.raises(ParamsError, match="no such parameter file"):
        read_params(tmp_path / "nope.toml")
    # A top-level text setting (tune's recommended = NAME) round-trips, written before the tables.
    write_params(tmp_path / "r.toml", {"identified": {"delay_s": 0.2}, "recommended": "model"})
    assert (tmp_path / "r.toml").read_text().startswith('recommended = "model"\n')
    assert read_params(tmp_path / "r.toml") == {"recommended": "model", "identified": {"delay_s": 0.2}}
    with pytest.raises(ParamsError, match="cannot be written"):
        write_params(tmp_path / "o.toml", {"a": {"x": ["1", "2"]}})
    # a list of numbers is an array (an interval, a band); None is written as nan
    write_params(tmp_path / "l.toml", {"a": {"x": [1, 2.5], "b": {"y": [None, 0.1]}}})
    back = read_params(tmp_path / "l.toml")
    assert back["a"]["x"] == [1, 2.5] and math.isnan(back["a"]["b"]["y"][0]) and back["a"]["b"]["y"][1] == 0.1
    with pytest.raises(ParamsError, match="one level"):
        write_params(tmp_path / "o.toml", {"a": {"b": {"c": {"d": 1}}}})
    assert not (tmp_path / "o.toml").exists()
