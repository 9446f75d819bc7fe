"""tune's building blocks: Allan deviation against known noise, the model's predicted tilt, the search."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from tiltlog.errors import ParamsError
from tiltlog.log import Log
from tiltlog.paramset import Identified
from tiltlog.simulate import RigConfig, simulate
from tiltlog.sysid.model import SensorModel
from tiltlog.sysid.noise import allan_deviation, gyro_noise, predicted_tilt, _fit_terms
from tiltlog.tune import REGULARISATION, SEARCH_SPACE, starting_params, tune_method


@pytest.mark.parametrize("fs, N, K", [(100.0, 0.03, 0.003), (500.0, 0.1, 0.01)])
def test_allan_terms_of_white_noise_plus_rate_random_walk(fs, N, K):
    dt = 1 / fs
    n = int(1800 * fs)
    n_fits, k_fits = [], []
    for seed in range(5):
        rng = np.random.default_rng(seed)
        rate = rng.normal(0, N / math.sqrt(dt), n) + np.cumsum(rng.normal(0, K * math.sqrt(dt), n))
        tau, adev = allan_deviation([np.cumsum(rate) * dt], dt)
        _, n_fit, k_fit = _fit_terms(tau, adev, duration_s=1800.0)
        n_fits.append(n_fit)
        k_fits.append(k_fit)
    assert np.median(n_fits) == pytest.approx(N, rel=0.05)
    # The rate random walk shows only at long tau, where 30 min hold few independent clusters:
    # single fits scatter by tens of percent, their median is close.
    assert np.median(k_fits) == pytest.approx(K, rel=0.2)


def test_gyro_noise_at_rest_from_a_log():
    fs = 100.0
    rng = np.random.default_rng(7)
    n = int(300 * fs)
    gyro = 0.4 + rng.normal(0, 0.03 / math.sqrt(1 / fs), n)
    log = Log.from_arrays(np.zeros(n), gyro, fs, encoder_deg=np.zeros(n))
    fit = gyro_noise(log)
    assert fit.source == "rest"
    assert fit.arw_dps_rt_hz == pytest.approx(0.03, rel=0.1)
    assert fit.q_angle_deg2(1 / fs) == pytest.approx(0.03**2 / fs, rel=0.2)


@pytest.mark.parametrize("sensor", [
    SensorModel("first_order", delay_s=0.1, tau_s=0.5),
    SensorModel("second_order", delay_s=0.05, f0_hz=0.5, zeta=0.7),
    SensorModel("moving_average", delay_s=0.2, window_s=0.6),
])
def test_predicted_tilt_follows_the_model_response(sensor):
    fs = 200.0
    t = np.arange(0, 120, 1 / fs)
    f0 = 0.3
    x = np.sin(2 * np.pi * f0 * t)
    y = predicted_tilt(x, sensor, fs)
    H = sensor.response(np.array([f0]))[0]
    expect = abs(H) * np.sin(2 * np.pi * f0 * t + np.angle(H))
    assert_allclose(y[int(30 * fs):], expect[int(30 * fs):], atol=0.02)


def test_search_never_worse_than_its_start_and_stays_in_bounds():
    log = simulate(RigConfig(profile="swing", duration_s=40.0, seed=4)).to_log()
    ident = Identified(SensorModel("moving_average", delay_s=0.2, window_s=0.6), {"sample_rate_hz": 100.0})
    start = starting_params(log, ident)
    for m in ("paper", "model"):
        t = tune_method(m, log, ident, start.table)
        # the penalised cost never rises; the RMS itself may by the penalty's share at most
        assert t.rms_tuned_deg <= t.rms_start_deg * (1 + REGULARISATION * 4 * len(SEARCH_SPACE[m]))
        assert t.held_out_chosen_deg <= t.held_out_start_deg + 1e-12   # the never-worse rule
        for name in ("A1_deg2", "q_angle_deg2_per_s"):
            ratio = t.tuned[name] / start.table[name]
            assert 10**-2.01 <= ratio <= 10**2.01


def test_tune_refuses_a_log_without_encoder():
    log = simulate(RigConfig(profile="swing", duration_s=20.0, seed=4)).to_log()
    from dataclasses import replace

    ident = Identified(SensorModel("none", delay_s=0.2), {})
    with pytest.raises(ParamsError, match="encoder"):
        tune_method("paper", replace(log, encoder_deg=None), ident, starting_params(log, ident).table)


@pytest.mark.slow
def test_model_is_tuned_with_the_gyro_lag_it_runs_with():
    # A simulated MLX90609-like gyro lags ~10 ms. fuse/report run `model` with the identified lag
    # compensated, so its search must start from (and keep) that lag; the paper's methods run without.
    log = simulate(RigConfig(profile="swing", duration_s=40.0, seed=4)).to_log()
    ident = Identified(SensorModel("moving_average", delay_s=0.2, window_s=0.6),
                       {"sample_rate_hz": 100.0, "gyro_lag_s": 0.0099})
    from tiltlog.tune import tune

    res = tune(log, ident, methods=("paper", "model", "tilt"))
    assert res.methods["model"].start["gyro_lag_s"] == pytest.approx(0.0099)
    assert res.methods["model"].tuned["gyro_lag_s"] == pytest.approx(0.0099)
    assert res.methods["paper"].tuned["gyro_lag_s"] == 0.0
    assert res.untuned["tilt"]["gyro_lag_s"] == 0.0
    assert res.paramset().methods["model"]["gyro_lag_s"] == pytest.approx(0.0099)
    # and the lag is worth having: the same search without it ends clearly worse
    start = starting_params(log, ident)
    without = tune_method("model", log, ident, {**start.table, "gyro_lag_s": 0.0})
    assert res.methods["model"].rms_tuned_deg < 0.8 * without.rms_tuned_deg


@pytest.mark.slow
def test_tune_starts_from_the_cli_defaults_where_the_data_driven_start_is_worse(monkeypatch):
    """Issue 21: the data-driven start must not be worse than the CLI defaults on the log it comes from."""
    import sys

    from tiltlog.tune import StartingValues, cli_default_start, identify_for_tuning, tune
    from tiltlog.tune_score import mean_rms, whole_log

    log = simulate(RigConfig(profile="swing", duration_s=30.0, seed=4)).to_log()
    ident = identify_for_tuning([log])
    tune_mod = sys.modules["tiltlog.tune"]          # the module (tiltlog.tune is the API function)
    real = tune_mod.starting_params

    def bad_start(logs, identified):
        s = real(logs, identified)
        return StartingValues({**s.table, "beta_rad_s": 0.05, "delay_s": 3.0}, {**s.sources, "beta_rad_s": "made bad"})

    monkeypatch.setattr(tune_mod, "starting_params", bad_start)
    result = tune([log], ident, methods=("cf",))
    t = result.methods["cf"]
    d = cli_default_start("cf", log, ident)
    assert t.start_from == "defaults" and t.start["beta_rad_s"] == d["beta_rad_s"] == 1.0
    assert "started from the CLI defaults" in t.start_note
    assert "started from the CLI defaults" in result.paramset().notes["cf"]["note"]
    # and the chosen values are no worse than the defaults on the tuning log
    w = [whole_log(0, log, 2.0)]
    assert mean_rms("cf", [log], w, t.chosen, ident) <= mean_rms("cf", [log], w, d, ident) * 1.02
    # with the real start: from the data exactly when it is no worse than the defaults
    monkeypatch.setattr(tune_mod, "starting_params", real)
    s = tune_mod.method_start(real([log], ident), "cf", log, ident)
    better = mean_rms("cf", [log], w, s, ident) <= mean_rms("cf", [log], w, d, ident)
    assert tune([log], ident, methods=("cf",)).methods["cf"].start_from == ("data" if better else "defaults")
