"""tune judged by held-out error: the blocked split, the never-worse rule, bound flags, several logs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tiltlog.io.params_file import read_params, write_params
from tiltlog.log import Log
from tiltlog.paramset import Identified, ParamSet
from tiltlog.simulate import RigConfig, simulate
from tiltlog.sysid.model import SensorModel
from tiltlog.tune import search, tune, tune_method
from tiltlog.tune_score import blocked_split, mean_rms, whole_log

FS = 100.0
IDENT = Identified(SensorModel("none", delay_s=0.0), {"sample_rate_hz": FS})


def _two_faced_log(seed: int = 0) -> Log:
    """A log whose fitted blocks and held-out blocks want opposite parameters.

    The tilt sensor reads the angle plus 1 deg of white noise, the gyro is exact. On the blocks
    the search fits (the even blocks of the blocked split) the encoder reads what the tilt sensor
    reads, so there the best estimate is the raw tilt (trust the tilt: a fast crossover); on the
    held-out blocks the encoder reads the true angle, where trusting the tilt is worse than the
    balanced start. The estimates do not depend on the encoder, so the causal run carries nothing
    from one block into the next that could hide the overfit.
    """
    rng = np.random.default_rng(seed)
    n = int(66 * FS)
    t = np.arange(n) / FS
    theta = 20 * np.sin(2 * np.pi * 0.3 * t) + 10 * np.sin(2 * np.pi * 0.07 * t)
    rate = np.gradient(theta, 1 / FS)
    tilt = theta + 1.0 * rng.standard_normal(n)
    probe = Log.from_arrays(theta, rate, FS, encoder_deg=theta)
    fit, _ = blocked_split(0, probe, 2.0)
    encoder = np.where(fit.mask, tilt, theta)
    return Log.from_arrays(tilt, rate + 0.01 * rng.standard_normal(n), FS, encoder_deg=encoder,
                           tilt_new=np.ones(n, dtype=bool))


START = {"A1_deg2": 0.25, "q_angle_deg2_per_s": 0.2, "q_bias_dps2_per_s": 1e-4, "p0_bias_dps2": 1.0,
         "gyro_lag_s": 0.0, "beta_rad_s": 1.0, "delay_s": 0.0}


def test_blocked_split_alternates_contiguous_blocks_inside_the_window():
    log = _two_faced_log()
    fit, held = blocked_split(0, log, 2.0)
    assert not (fit.mask & held.mask).any()
    assert not (fit.mask | held.mask)[: int(2 * FS)].any()           # warm-up left out
    assert (fit.mask | held.mask)[int(2 * FS):].all()
    edges = np.flatnonzero(np.diff(fit.mask.astype(int)) != 0)
    assert len(edges) == 8                           # into the first block, then 7 between 8 blocks of 8 s
    assert abs(fit.mask.sum() - held.mask.sum()) <= 1


def test_held_out_rule_keeps_the_start_when_the_search_overfits():
    log = _two_faced_log()
    # on the blocks it fits, the search finds a much better point (towards the raw tilt) ...
    fit, held = blocked_split(0, log, 2.0)
    r = search("cf", [log], [fit], IDENT, START)
    assert r.rms_deg < r.rms_start_deg and r.table["beta_rad_s"] > 3 * START["beta_rad_s"]
    assert mean_rms("cf", [log], [held], r.table, IDENT) > mean_rms("cf", [log], [held], START, IDENT)
    t = tune_method("cf", log, IDENT, START)
    # ... which is worse held out: the start is kept, and the reason says so
    assert t.held_out_tuned_deg > t.held_out_start_deg
    assert t.kept_start and dict(t.chosen) == START
    assert "kept the starting values" in t.reason and "held out" in t.reason


@pytest.mark.slow
def test_kept_start_is_written_and_reported(tmp_path):
    log = _two_faced_log()
    res = tune(log, IDENT, methods=("cf", "kf"))
    ps = res.paramset()
    for m in ("cf", "kf"):
        assert res.methods[m].kept_start, m
    assert ps.methods["kf"]["A1_deg2"] == res.methods["kf"].start["A1_deg2"]
    assert ps.methods["cf"]["beta_rad_s"] == res.methods["cf"].start["beta_rad_s"]
    from tiltlog.render.tune_text import format_tuning

    assert "cf: kept the starting values" in format_tuning(res, ["x"], [])
    p = tmp_path / "p.toml"
    write_params(p, ps.to_tables())
    back = ParamSet.from_tables(read_params(p), source=str(p))
    assert "kept the starting values" in back.notes["kf"]["note"]
    # and report --params says so too
    from tiltlog.analysis import analyse
    from tiltlog.render.markdown import render_markdown

    md = render_markdown([analyse(log, paramset=back, methods=("tilt", "gyro", "cf", "kf"))], ["x"], [{}])
    assert "`kf`: kept the starting values" in md


def test_a_search_that_ends_on_its_box_is_flagged_in_the_output_and_the_file(tmp_path):
    # the tilt sensor's noise is 0.5 deg but the start says 0.003 deg: the search wants A1 up by
    # far more than the box (two decades) allows
    rng = np.random.default_rng(3)
    n = int(40 * FS)
    t = np.arange(n) / FS
    theta = 20 * np.sin(2 * np.pi * 0.3 * t)
    rate = np.gradient(theta, 1 / FS)
    log = Log.from_arrays(theta + 0.5 * rng.standard_normal(n), rate + 0.02 * rng.standard_normal(n), FS,
                          encoder_deg=theta, tilt_new=np.ones(n, dtype=bool))
    start = {**START, "A1_deg2": 1e-5}
    t_ = tune_method("kf", log, IDENT, start)
    assert any(f.startswith("A1_deg2 (upper bound") for f in t_.at_bound)
    assert t_.tuned["A1_deg2"] == pytest.approx(1e-3, rel=0.15)    # on the edge, not past it
    assert "ended on their bound" in t_.reason
    from tiltlog.render.tune_text import format_tuning, tuning_dict

    from tiltlog.tune import TuneResult, StartingValues

    res = TuneResult(IDENT, StartingValues(start, {}), {"kf": t_}, "kf", math.nan)
    assert "A1_deg2 (upper bound" in format_tuning(res, ["x"], [])
    assert tuning_dict(res, ["x"], [])["methods"]["kf"]["at_bound"] == list(t_.at_bound)
    p = tmp_path / "p.toml"
    write_params(p, res.paramset().to_tables())
    assert read_params(p)["kf"]["at_bound"].startswith("A1_deg2 (upper bound")


def test_never_worse_than_the_start_held_out_on_a_simulated_rig():
    tune_log = simulate(RigConfig(profile="one-direction", duration_s=40.0, seed=5)).to_log()
    other = simulate(RigConfig(profile="swing", duration_s=40.0, seed=6)).to_log()
    ident = Identified(SensorModel("moving_average", delay_s=0.2, window_s=0.6),
                       {"sample_rate_hz": 100.0, "gyro_lag_s": 0.0099})
    res = tune(tune_log, ident, methods=("cf", "paper", "model"), validate=[other])
    for m, t in res.methods.items():
        assert t.held_out_chosen_deg <= t.held_out_start_deg + 1e-12, m
        assert np.mean(t.held_out_rms_deg) <= np.mean(t.validate_start_deg) + 1e-12, m
        if t.kept_start:
            assert dict(t.chosen) == dict(t.start) and t.reason


def test_several_logs_mean_error_and_leave_one_log_out():
    a = simulate(RigConfig(profile="swing", duration_s=30.0, seed=1)).to_log()
    b = simulate(RigConfig(profile="fast", duration_s=30.0, seed=2)).to_log()
    ident = Identified(SensorModel("moving_average", delay_s=0.2, window_s=0.6),
                       {"sample_rate_hz": 100.0, "gyro_lag_s": 0.0099})
    res = tune([a, b], ident, methods=("model",))
    t = res.methods["model"]
    assert t.held_out_how.startswith("leave-one-log-out")
    # the fitted figure is the mean of the per-log RMS errors
    per_log = [mean_rms("model", [lg], [whole_log(0, lg, 2.0)], t.tuned, ident) for lg in (a, b)]
    assert t.rms_tuned_deg == pytest.approx(np.mean(per_log), rel=1e-12)
    # the starting values are the two logs' geometric mean
    from tiltlog.tune import starting_params

    sa, sb, sab = (starting_params(x, ident).table for x in (a, b, [a, b]))
    assert sab["A1_deg2"] == pytest.approx(math.sqrt(sa["A1_deg2"] * sb["A1_deg2"]), rel=1e-12)
    assert t.held_out_chosen_deg <= t.held_out_start_deg + 1e-12


def test_one_run_without_validate_is_told_to_tune_other_motions_too():
    from tiltlog.render.tune_text import format_tuning, tuning_dict
    from tiltlog.tune import one_motion_advice

    a = simulate(RigConfig(profile="swing", duration_s=30.0, seed=1)).to_log()
    b = simulate(RigConfig(profile="fast", duration_s=30.0, seed=2)).to_log()
    ident = Identified(SensorModel("moving_average", delay_s=0.2, window_s=0.6),
                       {"sample_rate_hz": 100.0, "excited_band_hz": [0.1953125, 1.07421875]})
    advice = one_motion_advice([a], (), ident)
    assert advice.startswith("tuned on one run, exciting 0.2-1.1 Hz:") and "tiltlog tune A B C" in advice
    assert one_motion_advice([a, b], (), ident) == ""  # several runs: held out leave-one-log-out
    assert one_motion_advice([a], [b], ident) == ""  # a --validate run of another motion decides
    assert "exciting" not in one_motion_advice([a], (), IDENT)  # no band known: no band said
    res = tune([a], ident, methods=("cf",))
    assert res.advice == advice
    assert format_tuning(res, ["a.csv"], []).splitlines()[-1] == f"note: {advice}"
    assert tuning_dict(res, ["a.csv"], [])["advice"] == advice
    assert tune([a, b], ident, methods=("cf",)).advice == ""


def _tuning(method: str, held_deg: float, validate_deg: tuple = ()):
    from tiltlog.tune import MethodTuning

    return MethodTuning(method, {}, {}, held_deg, held_deg, held_deg, held_deg, "test", (), 0,
                        validate_deg, validate_deg)


def test_model_is_kept_unless_halved_with_one_log_or_several_without_validate():
    from tiltlog.tune import PREFER_MODEL, recommend

    close = {"model": _tuning("model", 1.0), "horizon": _tuning("horizon", 0.8)}
    for n in (1, 3):  # blocks of one run, or leave-one-log-out over runs that may share one motion
        rec, why = recommend(close, n_logs=n, validated=False)
        assert rec == "model" and "does not halve model's 1.000 deg" in why
    assert "3 logs" in recommend(close, n_logs=3, validated=False)[1]
    halved = {"model": _tuning("model", 1.0), "horizon": _tuning("horizon", PREFER_MODEL * 0.99)}
    assert recommend(halved, n_logs=3, validated=False)[0] == "horizon"
    # a --validate log of another motion decides alone
    val = {"model": _tuning("model", 1.0, (1.0,)), "horizon": _tuning("horizon", 0.8, (0.8,))}
    assert recommend(val, n_logs=1, validated=True) == ("horizon", "lowest --validate RMS, 0.800 deg")
