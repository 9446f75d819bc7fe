"""Time-domain refinement: its predictor, its effective sample count, and what it fixes on short swings."""


import numpy as np
import pytest

from tiltlog.simulate import RigConfig, simulate
from tiltlog.sysid.identify import identify
from tiltlog.sysid.model import SensorModel
from tiltlog.sysid.output_error import _Predictor
from tiltlog.sysid.refine import _effective_n


@pytest.mark.parametrize("model", [
    SensorModel("first_order", delay_s=0.1234, tau_s=0.4, accel_s2=0.005),
    SensorModel("second_order", delay_s=0.031, f0_hz=0.8, zeta=0.6),
    SensorModel("moving_average", delay_s=0.2, window_s=0.6),
])
def test_predictor_gives_the_steady_state_response_with_a_fractional_delay(model):
    fs, f0 = 50.0, 0.37
    t = np.arange(int(200 * fs)) / fs
    # 1 deg: the accelerometer's large-angle and centripetal parts (cos th, th'^2 sin th) are ~1e-4 deg
    x = 1.0 * np.sin(2 * np.pi * f0 * t)
    y = _Predictor(x, int(40 * fs), x.size, fs)(model)        # 40 s of real history before the stretch
    H = model.response(np.array([f0]))[0]
    expect = 1.0 * abs(H) * np.sin(2 * np.pi * f0 * t[int(40 * fs):] + np.angle(H))
    # (the last second: the history's end is a kink, which the zero-phase acceleration term smears)
    np.testing.assert_allclose(y[:-50], expect[:-50], atol=2e-4)


def test_predictor_acceleration_term_is_the_linearised_accelerometer_tilt():
    # th + (r/g)(th'' cos th - th'^2 sin th) at 30 deg + 20 deg swings, against the same formula in time
    fs, f0 = 50.0, 0.5
    t = np.arange(int(120 * fs)) / fs
    w = 2 * np.pi * f0
    x = 20 * np.sin(w * t)
    m = SensorModel("none", delay_s=0.0, accel_s2=0.01)
    y = _Predictor(x, int(40 * fs), x.size, fs, offset_deg=30.0)(m)
    tt = t[int(40 * fs):]
    th = np.deg2rad(30 + 20 * np.sin(w * tt))
    om, al = np.deg2rad(20 * w * np.cos(w * tt)), np.deg2rad(-20 * w * w * np.sin(w * tt))
    expect = 20 * np.sin(w * tt) + 0.01 * np.rad2deg(al * np.cos(th) - om**2 * np.sin(th))
    np.testing.assert_allclose(y[100:-100], expect[100:-100], atol=2e-3)


def test_effective_sample_count_of_white_and_of_correlated_noise():
    rng = np.random.default_rng(3)
    n = 20000
    assert _effective_n(rng.normal(size=n)) == pytest.approx(n, rel=0.05)
    rho = 0.9
    e = rng.normal(size=n)
    ar = np.empty(n)
    ar[0] = e[0]
    for k in range(1, n):
        ar[k] = rho * ar[k - 1] + e[k]
    assert _effective_n(ar) == pytest.approx(n * (1 - rho) / (1 + rho), rel=0.25)


@pytest.mark.parametrize("opts, seed, rel_bw", [
    (dict(tilt_filter="first_order", tilt_bandwidth_hz=0.16, tilt_delay_s=0.1), 1, 0.06),   # the paper's sensor
    (dict(tilt_filter="first_order", tilt_bandwidth_hz=0.16, tilt_delay_s=0.1), 2, 0.06),
    (dict(tilt_filter="second_order", tilt_bandwidth_hz=0.3, tilt_delay_s=0.3), 1, 0.06),
    (dict(tilt_filter="first_order", tilt_bandwidth_hz=0.5, tilt_delay_s=0.4, tilt_noise_deg=0.3), 3, 0.15),  # noisy
])
def test_a_60_s_swing_identifies_a_slow_lag(opts, seed, rel_bw):
    # A swing excites a narrow band; from 60 s the Bode fit alone found tau = 0.49 s for tau = 1 s
    # (and a moving average for the second order). The time domain gets the family and the lag.
    cfg = RigConfig(profile="swing", duration_s=60.0, seed=seed, **opts)
    truth = cfg.sensor_model()
    ident = identify(simulate(cfg).to_log())
    assert ident.refined is not None
    m = ident.model
    assert m.kind == truth.kind
    assert m.bandwidth_hz == pytest.approx(truth.bandwidth_hz, rel=rel_bw)
    assert m.group_delay_s == pytest.approx(truth.group_delay_s, abs=0.03)
    assert m.delay_s == pytest.approx(truth.delay_s, abs=0.03)
    assert ident.refined.rms_residual_deg < 0.4


def test_the_refined_family_stays_unless_another_is_clearly_better():
    cfg = RigConfig(profile="fast", duration_s=60.0, seed=4)             # a moving average, broadband motion
    ident = identify(simulate(cfg).to_log())
    r = ident.refined
    assert ident.fit.model.kind == r.model.kind == "moving_average"
    assert r.model.window_s == pytest.approx(0.6, rel=0.02) and r.model.delay_s == pytest.approx(0.2, abs=0.005)
    sse = {k: v[1] for k, v in r.candidates.items()}
    assert min(sse.values()) > 0.8 * sse["moving_average"]      # no rival clearly better: it stays
    assert ident.to_dict()["model"] == r.model.to_dict()


def test_no_encoder_no_refinement():
    from dataclasses import replace

    log = simulate(RigConfig(profile="fast", duration_s=60.0, seed=4)).to_log()
    ident = identify(replace(log, encoder_deg=None))
    assert ident.refined is None
    assert ident.model == ident.fit.model
