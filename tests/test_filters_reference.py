"""Fast filters == their literal per-sample twins (tiltlog.filters.reference), to 1e-9 deg."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from filters_reference import ref_augmented
from tiltlog.filters.reference import ref_cf, ref_gyro, ref_horizon, ref_kf, ref_mkf, ref_model, ref_paper
from filters_sim import simulate
from tiltlog.filters import (complementary, delayed_horizon, gyro_integral, kalman, model_kalman,
                             modified_kalman, paper_scheme)
from tiltlog.sysid.model import SensorModel

ATOL = 1e-9
QA, QB, A1 = 1e-4, 1e-6, 0.3


def small_log(n=400, fs=100.0, update_hz=None, seed=3, sensor=None):
    log, _ = simulate(seed=seed, fs=fs, duration_s=n / fs, sensor=sensor or SensorModel("none", delay_s=0.05),
                      update_hz=update_hz)
    return log


def irregular_mask(n, seed=5):
    rng = np.random.default_rng(seed)
    m = rng.random(n) < 0.3
    m[0] = True
    return m


MASKS = ["all", "every3", "held75", "irregular"]


def mask_for(kind, log):
    n = log.n_samples
    if kind == "all":
        return None
    if kind == "every3":
        m = np.zeros(n, bool)
        m[::3] = True
        return m
    if kind == "held75":  # 75 Hz on a 100 Hz grid: gaps 1,1,2 (periodic pattern)
        return small_log(n, update_hz=75).tilt_new
    return irregular_mask(n)


def test_gyro_integral_matches_loop():
    log = small_log()
    assert_allclose(gyro_integral(log.tilt_deg, log.gyro_dps, log.dt_s), ref_gyro(log.tilt_deg, log.gyro_dps, log.dt_s),
                    atol=ATOL, rtol=0)


@pytest.mark.parametrize("N", [0, 1, 7])
@pytest.mark.parametrize("beta", [0.3, 1.0, 20.0])
def test_cf_matches_reference(N, beta):
    log = small_log()
    got = complementary(log.tilt_deg, log.gyro_dps, log.dt_s, beta, N)
    assert_allclose(got, ref_cf(log.tilt_deg, log.gyro_dps, log.dt_s, beta, N), atol=ATOL, rtol=0)


@pytest.mark.parametrize("mask", MASKS)
def test_kf_matches_reference(mask):
    log = small_log()
    m = mask_for(mask, log)
    th, b = kalman(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB, tilt_new=m)
    rth, rb = ref_kf(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB, new=m)
    assert_allclose(th, rth, atol=ATOL, rtol=0)
    assert_allclose(b, rb, atol=ATOL, rtol=0)


@pytest.mark.parametrize("N", [0, 1, 2, 6])
@pytest.mark.parametrize("A2", [math.inf, 4.0])
def test_mkf_matches_reference(N, A2):
    log = small_log(n=600)
    th, b = modified_kalman(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB, N, A2_deg2=A2)
    rth, rb = ref_mkf(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB, N, A2=A2)
    assert_allclose(th, rth, atol=ATOL, rtol=0)
    assert_allclose(b, rb, atol=ATOL, rtol=0)


@pytest.mark.parametrize("N", [1, 5])
@pytest.mark.parametrize("A2", [math.inf, 4.0])
def test_paper_matches_reference(N, A2):
    log = small_log(n=500)
    th, b = paper_scheme(log.tilt_deg, log.gyro_dps, log.dt_s, 1.0, A1, QA, QB, N, A2_deg2=A2)
    rth, rb = ref_paper(log.tilt_deg, log.gyro_dps, log.dt_s, 1.0, A1, QA, QB, N, A2=A2)
    assert_allclose(th, rth, atol=ATOL, rtol=0)
    assert_allclose(b, rb, atol=ATOL, rtol=0)


@pytest.mark.parametrize("N", [0, 1, 5])
@pytest.mark.parametrize("mask", MASKS)
def test_horizon_matches_reference(N, mask):
    log = small_log()
    m = mask_for(mask, log)
    th, b = delayed_horizon(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB, N, tilt_new=m)
    rth, rb = ref_horizon(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB, N, new=m)
    assert_allclose(th, rth, atol=ATOL, rtol=0)
    assert_allclose(b, rb, atol=ATOL, rtol=0)


SENSORS = [
    SensorModel("first_order", delay_s=0.05, tau_s=0.2),
    SensorModel("second_order", delay_s=0.03, f0_hz=1.0, zeta=0.7),
    SensorModel("second_order", delay_s=0.0, f0_hz=2.0, zeta=0.3),
    SensorModel("moving_average", delay_s=0.04, window_s=0.1),
    SensorModel("none", delay_s=0.05),
]


@pytest.mark.parametrize("sensor", SENSORS, ids=lambda s: s.kind)
@pytest.mark.parametrize("mask", ["all", "held75", "irregular"])
def test_model_matches_reference(sensor, mask):
    log = small_log(sensor=sensor)
    m = mask_for(mask, log)
    th, b = model_kalman(log.tilt_deg, log.gyro_dps, log.dt_s, sensor, A1, QA, QB, tilt_new=m)
    rth, rb = ref_model(log.tilt_deg, log.gyro_dps, log.dt_s, sensor, A1, QA, QB, new=m)
    assert_allclose(th, rth, atol=ATOL, rtol=0)
    assert_allclose(b, rb, atol=ATOL, rtol=0)


@pytest.mark.parametrize("mask", ["all", "held75"])
def test_long_log_reaches_steady_state_and_still_matches(mask):
    """Long enough (with fast-converging parameters) that the transient ends and the
    steady-state / periodic fast paths carry most of the log."""
    log = small_log(n=4000)
    m = mask_for(mask, log)
    qa, qb = 0.1, 1.0      # transient ~1100 updates (checked), so the fast paths carry the rest
    th, b = delayed_horizon(log.tilt_deg, log.gyro_dps, log.dt_s, A1, qa, qb, 3, tilt_new=m)
    rth, rb = ref_horizon(log.tilt_deg, log.gyro_dps, log.dt_s, A1, qa, qb, 3, new=m)
    assert_allclose(th, rth, atol=ATOL, rtol=0)
    assert_allclose(b, rb, atol=ATOL, rtol=0)
    sensor = SensorModel("first_order", delay_s=0.03, tau_s=0.2)
    th, b = model_kalman(log.tilt_deg, log.gyro_dps, log.dt_s, sensor, A1, qa, qb, tilt_new=m)
    rth, rb = ref_model(log.tilt_deg, log.gyro_dps, log.dt_s, sensor, A1, qa, qb, new=m)
    assert_allclose(th, rth, atol=ATOL, rtol=0)
    assert_allclose(b, rb, atol=ATOL, rtol=0)
    th, b = modified_kalman(log.tilt_deg, log.gyro_dps, log.dt_s, A1, qa, qb, 4, A2_deg2=2.0)
    rth, rb = ref_mkf(log.tilt_deg, log.gyro_dps, log.dt_s, A1, qa, qb, 4, A2=2.0)
    assert_allclose(th, rth, atol=ATOL, rtol=0)
    assert_allclose(b, rb, atol=ATOL, rtol=0)


def test_reference_horizon_equals_reference_augmented():
    """Sanity of the twins themselves (the fast == augmented test is in test_filters_analytic)."""
    log = small_log(n=200)
    a = ref_horizon(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB, 4)
    b = ref_augmented(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB, 4)
    assert_allclose(a[0], b[0], atol=1e-9, rtol=0)
