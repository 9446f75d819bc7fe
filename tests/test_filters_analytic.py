"""Analytic properties: bias removal, exact delay compensation, equivalences, causality, scipy oracle."""


import numpy as np
import pytest
import scipy.signal
from numpy.testing import assert_allclose

from filters_reference import ref_augmented
from filters_sim import simulate
from tiltlog.filters import (METHODS, complementary, default_params, delayed_horizon, kalman, modified_kalman,
                             run_method)
from tiltlog.filters.complementary import lowpass_coefficients
from tiltlog.sysid.model import SensorModel


@pytest.mark.parametrize("beta, fs", [(1.0, 100.0), (0.2, 1000.0), (30.0, 50.0)])
def test_cf_coefficients_equal_scipy_bilinear(beta, fs):
    b, a = lowpass_coefficients(beta, 1.0 / fs)
    bs, as_ = scipy.signal.bilinear([beta], [1.0, beta], fs=fs)
    assert_allclose(b, bs, rtol=1e-14, atol=0)
    assert_allclose(a, as_, rtol=1e-14, atol=0)


def test_cf_output_equals_scipy_lfilter_on_the_difference():
    log, _ = simulate(seed=2, fs=100, duration_s=5, sensor=SensorModel("none", 0.1))
    N, beta = 10, 1.0
    g = np.concatenate([[0.0], np.cumsum(log.gyro_dps[:-1]) * log.dt_s])
    gd = np.concatenate([np.zeros(N), g[:-N]])
    bs, as_ = scipy.signal.bilinear([beta], [1.0, beta], fs=100)
    diff = log.tilt_deg - gd
    low = scipy.signal.lfilter(bs, as_, diff, zi=scipy.signal.lfilter_zi(bs, as_) * diff[0])[0]
    assert_allclose(complementary(log.tilt_deg, log.gyro_dps, log.dt_s, beta, N), gd + low, atol=1e-9, rtol=0)


def test_horizon_equals_augmented_state_kf():
    log, _ = simulate(seed=4, fs=100, duration_s=3, sensor=SensorModel("none", 0.06), update_hz=40)
    for N in (0, 3, 6):
        th, b = delayed_horizon(log.tilt_deg, log.gyro_dps, log.dt_s, 0.3, 1e-4, 1e-6, N, tilt_new=log.tilt_new)
        ath, ab = ref_augmented(log.tilt_deg, log.gyro_dps, log.dt_s, 0.3, 1e-4, 1e-6, N, new=log.tilt_new)
        assert_allclose(th, ath, atol=1e-9, rtol=0)
        assert_allclose(b, ab, atol=1e-9, rtol=0)


def test_kf_equals_mkf_with_zero_delay():
    log, _ = simulate(seed=5, fs=100, duration_s=20, update_hz=30)
    a = kalman(log.tilt_deg, log.gyro_dps, log.dt_s, 0.4, 1e-5, 1e-7, tilt_new=log.tilt_new)
    b = modified_kalman(log.tilt_deg, log.gyro_dps, log.dt_s, 0.4, 1e-5, 1e-7, 0, tilt_new=log.tilt_new)
    assert_allclose(a[0], b[0], atol=1e-12, rtol=0)
    assert_allclose(a[1], b[1], atol=1e-12, rtol=0)


def test_larsen_covariance_form_is_the_decimated_kalman_filter():
    """mkf with A2 = inf is the exact KF for 'one sample in N, measuring theta_{k-N}':
    Larsen's P <- P - F^N K S K^T F^NT equals the Bayesian update of the current state
    through the cross-covariance F^N P_{k-N} H^T (checked against the augmented-state KF,
    which fuses the same samples)."""
    N = 5
    log, _ = simulate(seed=6, fs=100, duration_s=4, sensor=SensorModel("none", N / 100))
    new = np.zeros(log.n_samples, bool)
    new[N::N] = True
    th, b = modified_kalman(log.tilt_deg, log.gyro_dps, log.dt_s, 0.3, 1e-4, 1e-6, N)
    ath, ab = ref_augmented(log.tilt_deg, log.gyro_dps, log.dt_s, 0.3, 1e-4, 1e-6, N, new=new)
    assert_allclose(th, ath, atol=1e-9, rtol=0)
    assert_allclose(b, ab, atol=1e-9, rtol=0)


@pytest.mark.parametrize("method", ["kf", "mkf", "paper", "horizon", "model"])
def test_constant_gyro_offset_shows_as_positive_bias(method):
    sensor = SensorModel("first_order", delay_s=0.2, tau_s=0.3)
    log, _ = simulate(seed=7, fs=100, duration_s=240, sensor=sensor, bias_dps=0.5, noise_free=True)
    p = default_params(log, sensor=sensor)
    est = run_method(method, log, p, sensor=sensor)
    tail = slice(-2000, None)
    tol = 0.05 if method in ("kf", "mkf", "paper") else 0.005   # kf/mkf/paper do not model the lag
    assert abs(np.mean(est.bias_dps[tail]) - 0.5) < tol


@pytest.mark.parametrize("method", ["mkf", "paper", "horizon", "model"])
@pytest.mark.parametrize("N", [1, 37])
def test_pure_delay_compensated_exactly_noise_free(method, N):
    """Pure delay, exact gyro, no bias: every correction is zero and the estimate is the truth."""
    sensor = SensorModel("none", delay_s=N / 100)
    log, _ = simulate(seed=8, fs=100, duration_s=30, sensor=sensor, bias_dps=0.0, noise_free=True)
    p = default_params(log, sensor=sensor, delay_samples=N)
    est = run_method(method, log, p, sensor=sensor)
    assert_allclose(est.theta_deg, log.truth_deg, atol=1e-9, rtol=0)


@pytest.mark.parametrize("sensor", [SensorModel("first_order", 0.1, tau_s=0.4),
                                    SensorModel("second_order", 0.05, f0_hz=0.5, zeta=0.6),
                                    SensorModel("moving_average", 0.1, window_s=0.3)], ids=lambda s: s.kind)
def test_model_compensates_lag_and_delay_exactly_noise_free(sensor):
    log, _ = simulate(seed=9, fs=100, duration_s=30, sensor=sensor, bias_dps=0.0, noise_free=True)
    est = run_method("model", log, default_params(log, sensor=sensor), sensor=sensor)
    assert_allclose(est.theta_deg, log.truth_deg, atol=1e-8, rtol=0)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("corrections", [False, True], ids=["plain", "gyro-corrections"])
def test_causal_future_perturbation_leaves_past_unchanged(method, corrections):
    sensor = SensorModel("first_order", delay_s=0.1, tau_s=0.3, accel_s2=0.005 if corrections else 0.0)
    log, _ = simulate(seed=10, fs=100, duration_s=20, sensor=sensor, update_hz=75)
    p = default_params(log, sensor=sensor)
    if corrections:  # a clipping, lagging gyro: the rebuild and the lag compensation must stay causal too
        from dataclasses import replace as _replace

        rail = float(np.quantile(np.abs(log.gyro_dps), 0.8))
        log = _replace(log, gyro_dps=np.clip(log.gyro_dps, -rail, rail))
        p = _replace(p, gyro_range_dps=rail, gyro_lag_s=0.01)
    k = 1234
    a = run_method(method, log, p, sensor=sensor).theta_deg
    rng = np.random.default_rng(0)
    tilt = log.tilt_deg.copy()
    tilt[k + 1:] += rng.normal(0, 5, tilt.size - k - 1)
    gyro = log.gyro_dps.copy()
    gyro[k:] += rng.normal(0, 50, gyro.size - k)   # u_k drives k -> k+1
    new = log.tilt_new.copy()
    new[k + 1:] = rng.random(new.size - k - 1) < 0.5
    from dataclasses import replace
    log2 = replace(log, tilt_deg=tilt, gyro_dps=gyro, tilt_new=new)
    b = run_method(method, log2, p, sensor=sensor).theta_deg
    assert_allclose(b[:k + 1], a[:k + 1], atol=1e-12, rtol=0)
    assert not np.allclose(b[k + 2:], a[k + 2:])


def test_held_repeats_are_not_measurements():
    """A held tilt value is fused once: marking the repeats 'new' changes the kf, the mask does not depend on values."""
    log, _ = simulate(seed=11, fs=100, duration_s=20, update_hz=25)
    a = kalman(log.tilt_deg, log.gyro_dps, log.dt_s, 0.5, 1e-5, 1e-7, tilt_new=log.tilt_new)[0]
    b = kalman(log.tilt_deg, log.gyro_dps, log.dt_s, 0.5, 1e-5, 1e-7, tilt_new=None)[0]
    assert not np.allclose(a, b, atol=1e-3)
    # perturbing held (not new) samples does not change anything
    tilt = log.tilt_deg.copy()
    tilt[~log.tilt_new] += 3.0
    c = kalman(tilt, log.gyro_dps, log.dt_s, 0.5, 1e-5, 1e-7, tilt_new=log.tilt_new)[0]
    assert_allclose(c, a, atol=1e-12, rtol=0)
