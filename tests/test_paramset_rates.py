"""What a params file carries: rate-free delays and noises, the new log's own clipping, old files."""

from __future__ import annotations

import json
import math

import pytest

from tiltlog.errors import ParamsError
from tiltlog.io.params_file import read_params, write_params
from tiltlog.paramset import ParamSet, params_from_table, table_from_params
from tiltlog.resolve import log_evidence, resolve_filter
from tiltlog.filters import FilterParams
from tiltlog.simulate import RigConfig, simulate

from cli_run import run

_200 = dict(gyro_rate_hz=200.0, encoder_rate_hz=200.0, truth_rate_hz=200.0)
_IDENT = {"sample_rate_hz": 100.0, "delay_s": 0.2, "model": {"kind": "moving_average", "window_s": 0.6}}

def resolve_params(method, log, identified, paramset=None, flags=None):
    """The parameters the one resolution gives, the file as it is (identification fixed, no choice by the encoder)."""
    from dataclasses import replace

    ps = replace(paramset, identified=identified) if paramset is not None else ParamSet(identified=identified)
    return resolve_filter(method, log_evidence(log, ps, identify=False), ps, flags, choose=False).params



@pytest.fixture(scope="module")
def logs():
    return {fs: simulate(RigConfig(profile="swing", duration_s=20.0, seed=3, **(_200 if fs == 200 else {}))).to_log()
            for fs in (100, 200)}


def test_table_round_trip_is_free_of_the_rate():
    p = FilterParams(beta_rad_s=2.0, A1_deg2=0.3, q_angle_deg2=9e-6, q_bias_dps2=9e-8, delay_samples=50)
    t = table_from_params(p, 100.0)
    assert t["delay_s"] == 0.5 and t["q_angle_deg2_per_s"] == pytest.approx(9e-4)
    assert "gyro_range_dps" not in t                  # inf (no rail seen) is never written
    at200 = params_from_table(t, 200.0)
    assert at200["delay_samples"] == 100
    assert at200["q_angle_deg2"] == pytest.approx(4.5e-6) and at200["q_bias_dps2"] == pytest.approx(4.5e-8)
    assert at200["A1_deg2"] == 0.3 and at200["beta_rad_s"] == 2.0   # per tilt reading / rad/s: unchanged


def test_a_file_tuned_at_100_hz_gives_the_same_delay_in_seconds_at_200_hz(logs):
    ps = ParamSet.from_tables({"identified": _IDENT, "paper": {"delay_s": 0.5, "q_angle_deg2_per_s": 9e-4}})
    p100 = resolve_params("paper", logs[100], ps.identified, ps)
    p200 = resolve_params("paper", logs[200], ps.identified, ps)
    assert logs[200].sample_rate_hz == 200.0
    assert p100.delay_samples == 50 and p200.delay_samples == 100
    assert p100.delay_samples / 100.0 == p200.delay_samples / 200.0
    assert p200.q_angle_deg2 == pytest.approx(p100.q_angle_deg2 / 2)


def test_old_files_with_per_sample_values_load_and_are_converted(tmp_path, logs):
    p = tmp_path / "old.toml"
    p.write_text('recommended = "paper"\n\n[identified]\nsample_rate_hz = 100.0\ndelay_s = 0.2\n\n'
                 '[identified.model]\nkind = "moving_average"\nwindow_s = 0.6\n\n'
                 '[paper]\nbeta_rad_s = 1.0\nA1_deg2 = 0.5\nq_angle_deg2 = 1e-05\nq_bias_dps2 = 1e-07\n'
                 'delay_samples = 50\n')
    ps = ParamSet.from_tables(read_params(p), source=str(p))
    assert ps.methods["paper"]["delay_s"] == pytest.approx(0.5)
    assert ps.methods["paper"]["q_angle_deg2_per_s"] == pytest.approx(1e-3)
    assert ps.methods["paper"]["q_bias_dps2_per_s"] == pytest.approx(1e-5)
    assert "delay_samples" not in ps.methods["paper"]
    got = resolve_params("paper", logs[200], ps.identified, ps)
    assert got.delay_samples == 100 and got.q_angle_deg2 == pytest.approx(5e-6)
    # and written back in the new form
    q = tmp_path / "new.toml"
    write_params(q, ps.to_tables())
    assert read_params(q)["paper"]["delay_s"] == pytest.approx(0.5)
    # the same through the command line, on the 200 Hz log
    log200 = tmp_path / "s200.csv"
    run("simulate", "swing", "-o", log200, "--duration-s", "20", "--seed", "3", "--gyro-rate-hz", "200",
        "--encoder-rate-hz", "200", "--truth-rate-hz", "200")
    f = json.loads(run("fuse", log200, "--params", p, "--json").stdout)
    assert f["method"] == "paper" and f["params"]["delay_samples"] == 100


def test_old_per_sample_values_without_a_rate_are_refused_not_guessed():
    with pytest.raises(ParamsError, match="sample_rate_hz"):
        ParamSet.from_tables({"paper": {"delay_samples": 50}})
    with pytest.raises(ParamsError, match="both"):
        ParamSet.from_tables({"identified": _IDENT, "paper": {"delay_samples": 50, "delay_s": 0.5}})


def test_a_file_never_switches_off_the_clipping_the_new_log_shows(tmp_path):
    calm = simulate(RigConfig(profile="swing", duration_s=30.0, seed=1)).to_log()
    clip = simulate(RigConfig(profile="swing", duration_s=30.0, seed=2, gyro_range_dps=40.0)).to_log()
    assert calm.gyro_saturation_dps is None and clip.gyro_saturation_dps == pytest.approx(40.0, rel=0.02)
    # an old file tuned where the gyro never clipped: it says gyro_range_dps = inf, for model and paper
    ps = ParamSet.from_tables({"identified": _IDENT, "model": {"A1_deg2": 0.05, "gyro_range_dps": math.inf},
                               "paper": {"gyro_range_dps": 60.0}})
    m = resolve_params("model", clip, ps.identified, ps)
    assert m.gyro_range_dps == pytest.approx(clip.gyro_saturation_dps)
    assert resolve_params("paper", clip, ps.identified, ps).gyro_range_dps == pytest.approx(clip.gyro_saturation_dps)
    assert resolve_params("model", calm, ps.identified, ps).gyro_range_dps == math.inf   # nothing seen, nothing rebuilt
    assert resolve_params("mkf", clip, ps.identified, ps).gyro_range_dps == math.inf     # its default: no rebuild
    # an explicit flag still wins
    assert resolve_params("model", clip, ps.identified, ps, {"gyro_range_dps": 1e6}).gyro_range_dps == 1e6
    # end to end: tune on the calm log, replay on the clipping one
    a, b = tmp_path / "calm.csv", tmp_path / "clip.csv"
    run("simulate", "swing", "-o", a, "--duration-s", "40", "--seed", "1")
    run("simulate", "swing", "-o", b, "--duration-s", "40", "--seed", "2", "--gyro-range-dps", "40")
    params = tmp_path / "p.toml"
    run("tune", a, "--methods", "model", "-o", params)
    assert "gyro_range_dps" not in read_params(params)["model"]
    with_file = json.loads(run("fuse", b, "--method", "model", "--params", params, "--json").stdout)
    off = json.loads(run("fuse", b, "--method", "model", "--params", params, "--gyro-range", "1e6", "--json").stdout)
    assert with_file["params"]["gyro_range_dps"] == pytest.approx(40.0, rel=0.02)
    assert with_file["rms_deg"] < 0.8 * off["rms_deg"]


@pytest.mark.slow
def test_tune_several_logs_with_a_validate_log_at_another_rate(tmp_path):
    a, b, c = tmp_path / "a.csv", tmp_path / "b.csv", tmp_path / "c.csv"
    run("simulate", "swing", "-o", a, "--duration-s", "30", "--seed", "1")
    run("simulate", "fast", "-o", b, "--duration-s", "30", "--seed", "2")
    run("simulate", "one-direction", "-o", c, "--duration-s", "30", "--seed", "3", "--gyro-rate-hz", "200",
        "--encoder-rate-hz", "200", "--truth-rate-hz", "200")
    params = tmp_path / "p.toml"
    d = json.loads(run("tune", a, b, "--methods", "paper,model", "--validate", c, "-o", params, "--json").stdout)
    assert d["logs"] == [str(a), str(b)]
    for m in ("paper", "model"):
        t = d["methods"][m]
        assert t["held_out_how"].startswith("leave-one-log-out")
        assert len(t["held_out_rms_deg"]) == 1 and t["held_out_rms_deg"][0] is not None
        worse = (t["held_out_tuned_deg"] > t["held_out_start_deg"]
                 or t["validate_tuned_rms_deg"][0] > t["validate_start_rms_deg"][0])
        assert (t["chosen"] == "start") == worse
    tables = read_params(params)
    rec = d["recommended"]
    # fuse on the 200 Hz log with the file reproduces the held-out figure tune printed
    f = json.loads(run("fuse", c, "--params", params, "--json").stdout)
    assert f["method"] == rec
    assert f["rms_deg"] == pytest.approx(d["methods"][rec]["held_out_rms_deg"][0], rel=1e-9)
    if "delay_s" in tables.get("paper", {}):
        fp = json.loads(run("fuse", c, "--method", "paper", "--params", params, "--json").stdout)
        assert fp["params"]["delay_samples"] == round(tables["paper"]["delay_s"] * 200)
