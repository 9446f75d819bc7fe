"""FilterParams, Estimate and run_method: validation, round trips, errors with messages."""

import math

import numpy as np
import pytest

from filters_sim import simulate
from tiltlog.errors import ParamsError
from tiltlog.filters import METHODS, Estimate, FilterParams, default_params, params_used, run_method
from tiltlog.sysid.model import SensorModel


def test_round_trip_and_unknown_key():
    p = FilterParams(beta_rad_s=2.0, A1_deg2=0.2, delay_samples=12)
    assert FilterParams.from_dict(p.to_dict()) == p
    assert FilterParams.from_dict({"delay_samples": 3.0}).delay_samples == 3
    with pytest.raises(ParamsError, match="unknown filter parameter"):
        FilterParams.from_dict({"beta": 1.0})
    assert math.isinf(FilterParams().A2_deg2)


@pytest.mark.parametrize("kw", [{"beta_rad_s": 0.0}, {"A1_deg2": -1.0}, {"delay_samples": -1},
                                {"delay_samples": 1.5}, {"q_angle_deg2": float("nan")}, {"A2_deg2": 0.0},
                                {"A1_deg2": "x"}])
def test_invalid_values_raise(kw):
    with pytest.raises(ParamsError):
        FilterParams(**kw)


def test_default_params_scale_with_rate():
    a, _ = simulate(fs=100, duration_s=2)
    b, _ = simulate(fs=1000, duration_s=2)
    pa, pb = default_params(a), default_params(b)
    assert pa.q_angle_deg2 == pytest.approx(10 * pb.q_angle_deg2)
    assert pa.q_bias_dps2 == pytest.approx(10 * pb.q_bias_dps2)
    s = SensorModel("first_order", delay_s=0.3, tau_s=0.2)
    assert default_params(a, sensor=s).delay_samples == 50          # group delay 0.5 s at 100 Hz
    assert default_params(a, sensor=s, delay_samples=7).delay_samples == 7
    assert pa.beta_rad_s == 1.0


def test_run_method_every_method_and_errors():
    s = SensorModel("first_order", delay_s=0.1, tau_s=0.2)
    log, _ = simulate(fs=100, duration_s=5, sensor=s)
    p = default_params(log, sensor=s)
    for m in METHODS:
        e = run_method(m, log, p, sensor=s)
        assert isinstance(e, Estimate) and e.method == m
        assert e.theta_deg.shape == (log.n_samples,)
        assert (e.bias_dps is None) == ("q_bias_dps2" not in params_used(m))  # a bias estimate iff a bias state
        assert set(params_used(m)) <= set(e.params)
    assert run_method("model", log, p, sensor=s).params["sensor_kind"] == "first_order"
    with pytest.raises(ParamsError, match="unknown method"):
        run_method("ekf", log, p)
    with pytest.raises(ParamsError, match="sensor"):
        run_method("model", log, p)
    with pytest.raises(ParamsError, match="> 0"):
        run_method("kf", log, FilterParams(q_bias_dps2=0.0))


def test_short_logs_do_not_crash():
    log, _ = simulate(fs=100, duration_s=0.05, sensor=SensorModel("none", 0.02))   # 5 samples
    p = FilterParams(delay_samples=20)
    s = SensorModel("moving_average", delay_s=0.1, window_s=0.2)
    for m in METHODS:
        e = run_method(m, log, p, sensor=s)
        assert np.isfinite(e.theta_deg).all()
