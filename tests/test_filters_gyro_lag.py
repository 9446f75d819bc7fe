"""Gyro-lag compensation: a literal loop, exact inversion of a discrete lag, and its use by run_method."""

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import signal

from tiltlog.filters import FilterParams, compensate_gyro_lag, run_method
from tiltlog.log import Log
from tiltlog.sysid.model import SensorModel


def literal(g, dt, tau):
    out = [g[0]]
    for k in range(1, len(g)):
        out.append(g[k] + tau / dt * (g[k] - g[k - 1]))
    return np.array(out)


def test_matches_literal_loop_and_inverts_a_backward_euler_lag():
    rng = np.random.default_rng(4)
    dt, tau = 0.01, 0.0099
    w = np.cumsum(rng.normal(size=500))
    assert_allclose(compensate_gyro_lag(w, dt, tau), literal(w, dt, tau), rtol=0, atol=1e-12)
    # A backward-Euler first-order lag y[k] = (tau y[k-1] + dt x[k]) / (tau + dt), started at rest:
    a = tau / (tau + dt)
    lagged = signal.lfilter([1 - a], [1, -a], w, zi=[a * w[0]])[0]
    assert_allclose(compensate_gyro_lag(lagged, dt, tau)[1:], w[1:], atol=1e-9)
    assert compensate_gyro_lag(w, dt, 0.0) is not None and np.array_equal(compensate_gyro_lag(w, dt, 0.0), w)


def test_run_method_compensates_the_gyro_before_filtering():
    fs, n = 100.0, 3000
    t = np.arange(n) / fs
    theta = 20 * np.sin(2 * np.pi * 0.5 * t)
    rate = np.gradient(theta) * fs
    a = math.exp(-1 / (fs * 0.01))
    gyro = signal.lfilter([1 - a], [1, -a], rate, zi=[a * rate[0]])[0] + 0.3
    log = Log.from_arrays(theta, gyro, fs, encoder_deg=theta)
    sensor = SensorModel("none", delay_s=0.0)
    p0 = FilterParams(A1_deg2=0.5, q_angle_deg2=1e-5, q_bias_dps2=1e-8)
    p1 = dataclasses.replace(p0, gyro_lag_s=0.01)
    for m in ("gyro", "kf", "horizon", "model"):
        direct = run_method(m, dataclasses.replace(log, gyro_dps=compensate_gyro_lag(gyro, 1 / fs, 0.01)), p0, sensor)
        via = run_method(m, log, p1, sensor)
        assert_allclose(via.theta_deg, direct.theta_deg, atol=1e-12)
        assert via.params["gyro_lag_s"] == 0.01
    # without bias, the compensated integral tracks far better than the lagged one
    unbiased = dataclasses.replace(log, gyro_dps=gyro - 0.3)
    err0 = np.abs(run_method("gyro", unbiased, p0).theta_deg - theta)[200:].max()
    err1 = np.abs(run_method("gyro", unbiased, p1).theta_deg - theta)[200:].max()
    assert err0 > 0.5 and err1 < err0 / 3


def test_negative_gyro_lag_is_rejected():
    from tiltlog.errors import ParamsError

    with pytest.raises(ParamsError):
        FilterParams(gyro_lag_s=-0.01)


def test_dynamic_acceleration_is_taken_out_of_the_tilt():
    from tiltlog.filters import remove_dynamic_acceleration

    fs = 200.0
    t = np.arange(0, 30, 1 / fs)
    theta = 15 * np.sin(2 * np.pi * 1.2 * t)
    rate = 15 * 2 * np.pi * 1.2 * np.cos(2 * np.pi * 1.2 * t)
    acc = -15 * (2 * np.pi * 1.2) ** 2 * np.sin(2 * np.pi * 1.2 * t)
    sensor = SensorModel("first_order", delay_s=0.1, tau_s=0.2, accel_s2=0.05 / 9.80665)
    clean = sensor.apply(theta, fs)
    tilt = clean + sensor.accel_s2 * sensor.apply(acc, fs)
    out = remove_dynamic_acceleration(tilt, rate, 1 / fs, sensor)
    term = np.abs(tilt - clean)[2000:].max()
    assert term > 0.5  # the term matters (~4 deg here)
    # the backward difference lags half a sample: what is left is ~1 % of the term
    assert np.abs(out - clean)[2000:].max() < 0.02 * term
    # causal: a change of the gyro at sample k changes nothing before k
    g2 = rate.copy()
    g2[3000:] += 5.0
    assert np.array_equal(remove_dynamic_acceleration(tilt, g2, 1 / fs, sensor)[:3000], out[:3000])
    assert remove_dynamic_acceleration(tilt, rate, 1 / fs, SensorModel("none")) is tilt
