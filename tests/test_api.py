"""The Python API (``tiltlog.load / identify / fuse / analyse / tune``) and the README's "From Python" example."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

import tiltlog
from tiltlog.analysis import fuse_log
from tiltlog.errors import ParamsError, UnitError
from tiltlog.io import load_log
from tiltlog.io.spec import parse_spec
from tiltlog.simulate import RigConfig, simulate

ROOT = Path(__file__).resolve().parents[1]
SWING = ROOT / "sample_logs" / "swing.csv"


@pytest.fixture(scope="module")
def log():
    return tiltlog.load(SWING)


@pytest.fixture(scope="module")
def short_csv(tmp_path_factory):
    p = tmp_path_factory.mktemp("api") / "short.csv"
    simulate(RigConfig(profile="swing", duration_s=32.0, seed=5)).write(p, "csv")
    return p


def test_top_level_names():
    for name in ("load", "identify", "fuse", "analyse", "tune", "Log", "TiltlogError"):
        assert name in tiltlog.__all__ and hasattr(tiltlog, name)


def test_load_takes_maps_and_units_like_the_cli(short_csv):
    a = tiltlog.load(short_csv, map={"gyro": "gyro_dps"}, unit={"gyro": "-deg/s"}, rate=50)
    b = load_log(short_csv, parse_spec(["gyro=gyro_dps"], ["gyro=-deg/s"]), rate_hz=50)
    assert a.sample_rate_hz == 50
    np.testing.assert_array_equal(a.gyro_dps, b.gyro_dps)
    np.testing.assert_array_equal(tiltlog.load(short_csv, map=["gyro=gyro_dps"], rate=50).gyro_dps, -a.gyro_dps)
    with pytest.raises(UnitError):
        tiltlog.load(short_csv, unit={"gyro": "furlongs"})


def test_identify_frame_and_dict(log, short_csv):
    one = tiltlog.identify(log)
    f = one.to_frame()
    assert len(f) == 1 and f.loc[0, "log"] == str(SWING)
    for col in ("delay_s", "group_delay_s", "bandwidth_hz", "gyro_bias_dps", "delay_samples", "model_kind"):
        assert col in f.columns
    assert f.loc[0, "group_delay_s"] == pytest.approx(one.identification.group_delay_s)
    assert one.to_dict() == one.identification.to_dict()
    json.dumps(one.to_dict(), allow_nan=False)
    bode = one.bode_frame()
    assert list(bode.columns) == ["f_hz", "magnitude_db", "phase_deg", "coherence", "model_magnitude_db",
                                  "model_phase_deg"]
    assert (bode["coherence"].between(0, 1)).all()
    two = tiltlog.identify([log, tiltlog.load(short_csv)], separately=True)
    assert len(two.to_frame()) == 2 and len(two.to_dict()["logs"]) == 2
    with pytest.raises(ParamsError):
        tiltlog.identify([])


def test_fuse_frame_columns_units_and_values(log):
    r = tiltlog.fuse(log, "mkf", delay_samples=40, A1_deg2=2.0)
    f = r.to_frame()
    assert list(f.columns) == ["time_s", "log_time_ns", "theta_deg", "bias_dps"]
    np.testing.assert_array_equal(f["time_s"], log.t_s)
    ref = fuse_log(log, method="mkf", overrides={"delay_samples": 40, "A1_deg2": 2.0}).result.estimate
    np.testing.assert_array_equal(f["theta_deg"], ref.theta_deg)
    d = r.to_dict()
    assert d["params"]["delay_samples"] == 40 and d["params"]["A1_deg2"] == 2.0
    json.dumps(d, allow_nan=False)
    assert list(tiltlog.fuse(log, "cf").to_frame().columns) == ["time_s", "log_time_ns", "theta_deg"]
    assert "gyro_corrected_dps" in tiltlog.fuse(log, "model").to_frame().columns


def test_fuse_rejects_unknown_and_unused_overrides(log):
    with pytest.raises(ParamsError, match="unknown parameter.*betta"):
        tiltlog.fuse(log, "paper", betta=2.0)
    with pytest.raises(ParamsError, match="kf does not use beta_rad_s"):
        tiltlog.fuse(log, "kf", beta_rad_s=2.0)
    with pytest.raises(ParamsError, match="unknown method"):
        tiltlog.fuse(log, "ekf")


def test_analyse_error_table(log):
    a = tiltlog.analyse(log, methods=["tilt", "gyro", "kf"])
    f = a.to_frame()
    assert list(f["method"]) == ["tilt", "gyro", "kf"]
    for col in ("rms_deg", "max_deg", "mean_deg", "bandwidth_hz", "bandwidth_lower_bound", "recommended"):
        assert col in f.columns
    assert f.loc[f.method == "kf", "rms_deg"].item() == pytest.approx(a.results["kf"].errors.rms_deg)
    assert f["recommended"].sum() == 1
    d = a.to_dict()
    assert d["log"] == str(SWING) and set(d["methods"]) == {"tilt", "gyro", "kf"}
    json.dumps(d, allow_nan=False)
    est = a.estimates_frame()
    assert list(est.columns) == ["time_s", "encoder_deg", "tilt_theta_deg", "gyro_theta_deg", "kf_theta_deg"]


def test_tune_frame_and_dict(short_csv):
    # several logs are tuned together (issue 10); a held-out log is passed as validate
    t = tiltlog.tune([tiltlog.load(short_csv)], methods=["cf"], validate=[tiltlog.load(SWING)])
    f = t.to_frame()
    assert list(f["method"]) == ["cf"] and f.loc[0, "rms_tuned_deg"] <= f.loc[0, "rms_start_deg"] + 1e-12
    assert np.isfinite(f.loc[0, "held_out_rms_deg"]) and "beta_rad_s" in f.columns
    d = t.to_dict()
    assert d["recommended"] == "cf" and d["validate"] == [str(SWING)]
    assert t.paramset().recommended == "cf"


def test_readme_from_python_example_runs(capsys, monkeypatch):
    text = (ROOT / "README.md").read_text()
    section = text.split("## From Python", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    monkeypatch.chdir(ROOT)
    exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "bandwidth_hz" in out and "rms_tuned_deg" in out


def test_log_slice_keeps_the_source_clock(log):
    from dataclasses import replace

    shifted = replace(log, t0_ns=1_704_067_200_000_000_007)
    part = shifted.slice(250, 400)
    assert part.t_s[0] == 0.0 and part.t0_ns == shifted.t0_ns + 2_500_000_000
