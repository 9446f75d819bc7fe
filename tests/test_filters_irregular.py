"""The irregular-gap path (tiltlog.filters._irregular) against a plain per-update loop and the literal twins.

Realistic tilt masks are not periodic: a 75 Hz sensor on a 1 kHz grid gives gaps of 13/14
samples, but a quantised value repeating across an update, a rest and clock jitter break
the pattern, so ``kalman_updates`` takes the blocked associative-element path.
"""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from filters_reference import ref_updates
from tiltlog.filters.reference import ref_horizon, ref_kf, ref_model
from filters_sim import simulate
from tiltlog.filters import delayed_horizon, kalman, model_kalman
from tiltlog.filters._engine import _period, kalman_updates
from tiltlog.filters._irregular import irregular_updates
from tiltlog.filters.angle_bias import angle_bias_model
from tiltlog.filters.lagmodel import lag_state_model
from tiltlog.sysid.model import SensorModel

ATOL = 1e-9


def realistic_mask(n, fs=1000.0, rate_hz=75.0, seed=0, p_repeat=0.08, p_jitter=0.05, rest=True):
    """``rate_hz`` updates on an ``fs`` grid, with repeated values (update not marked new),
    +-1 sample clock jitter and (optionally) a rest of ~1.5 s with no new value."""
    rng = np.random.default_rng(seed)
    idx = np.floor(np.arange(0.0, n / fs, 1.0 / rate_hz) * fs).astype(int)
    idx = idx + rng.choice([-1, 0, 1], idx.size, p=[p_jitter / 2, 1 - p_jitter, p_jitter / 2])
    keep = rng.random(idx.size) >= p_repeat
    if rest and idx.size > 400:
        a = int(rng.integers(100, idx.size - 300))
        keep[a:a + int(1.5 * rate_hz)] = False
    m = np.zeros(n, bool)
    m[np.clip(idx[keep], 0, n - 1)] = True
    m[0] = True
    return m


def random_gap_mask(n, seed=1, gmax=30):
    rng = np.random.default_rng(seed)
    idx = np.cumsum(rng.integers(1, gmax + 1, n))
    m = np.zeros(n, bool)
    m[idx[idx < n]] = True
    m[0] = True
    return m


MODELS = {
    "angle_bias": lambda dt, qa, qb: angle_bias_model(dt, qa, qb),
    "first_order": lambda dt, qa, qb: _lag(SensorModel("first_order", delay_s=0.0, tau_s=0.3), dt, qa, qb),
    "second_order": lambda dt, qa, qb: _lag(SensorModel("second_order", delay_s=0.0, f0_hz=0.6, zeta=0.4),
                                            dt, qa, qb),
    "moving_average": lambda dt, qa, qb: (*angle_bias_model(dt, qa, qb)[:2], np.array([1.0, -dt * 299 / 2])),
}


def _lag(sensor, dt, qa, qb):
    F, _, Q, H = lag_state_model(sensor, dt, qa, qb)
    return F, Q, H


def test_realistic_masks_are_not_periodic():
    for m in (realistic_mask(200_000), random_gap_mask(20_000)):
        assert _period(np.diff(np.flatnonzero(m))) == 0


@pytest.mark.parametrize("model", sorted(MODELS))
@pytest.mark.parametrize("mask", ["realistic", "random"])
def test_irregular_updates_match_the_per_update_loop(model, mask):
    """200 k samples at 1 kHz (~14 k updates; 3 levels of blocks) with the default (slowly converging) noise."""
    dt = 1e-3
    qa, qb = 0.03 ** 2 * dt, 0.003 ** 2 * dt
    F, Q, H = MODELS[model](dt, qa, qb)
    m = realistic_mask(200_000) if mask == "realistic" else random_gap_mask(60_000)
    idx = np.flatnonzero(m)
    rng = np.random.default_rng(7)
    d = rng.normal(size=idx.size) * 2.0
    dim = F.shape[0]
    P_first = 0.5 * np.eye(dim)
    P_first[1, 1] = 1.0
    got = irregular_updates(d, F, Q, H, 0.5, P_first, np.diff(idx))
    want = ref_updates(d, F, Q, H, 0.5, P_first, np.diff(idx))
    assert_allclose(got, want, atol=1e-11, rtol=0)
    # and through the dispatcher, with output rows
    C = np.eye(dim)[:2]
    assert_allclose(kalman_updates(d, F, Q, H, 0.5, P_first, np.diff(idx), C), want[:, :2].T, atol=1e-11, rtol=0)


@pytest.mark.parametrize("block", [1, 2, 5, 33, None, 10_000])
def test_any_block_size_gives_the_same_filter(block):
    dt = 0.01
    F, Q, H = MODELS["second_order"](dt, 1e-3, 1e-4)
    m = random_gap_mask(3000, seed=4, gmax=5)
    idx = np.flatnonzero(m)
    d = np.random.default_rng(2).normal(size=idx.size)
    P_first = 0.3 * np.eye(4)
    want = ref_updates(d, F, Q, H, 0.3, P_first, np.diff(idx))
    assert_allclose(irregular_updates(d, F, Q, H, 0.3, P_first, np.diff(idx), block=block), want,
                    atol=1e-12, rtol=0)


@pytest.mark.parametrize("U", [1, 2, 3, 17, 18])
def test_few_updates(U):
    F, Q, H = angle_bias_model(0.01, 1e-3, 1e-4)
    gaps = np.random.default_rng(U).integers(1, 9, max(U - 1, 0))
    d = np.linspace(-1, 1, U)
    P_first = np.diag([0.3, 1.0])
    assert_allclose(irregular_updates(d, F, Q, H, 0.3, P_first, gaps), ref_updates(d, F, Q, H, 0.3, P_first, gaps),
                    atol=1e-13, rtol=0)


def sim_log(sensor, n=12_000, fs=1000.0):
    log, _ = simulate(seed=11, fs=fs, duration_s=n / fs, sensor=sensor)
    m = realistic_mask(n, fs=fs, rate_hz=150.0, seed=3)
    assert _period(np.diff(np.flatnonzero(m))) == 0          # so the irregular path is the one tested
    return log, m


QA, QB, A1 = 1e-4, 1e-6, 0.3


def test_kf_and_horizon_match_twins_on_a_realistic_mask():
    log, m = sim_log(SensorModel("none", delay_s=0.005))
    th, b = kalman(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB, tilt_new=m)
    rth, rb = ref_kf(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB, new=m)
    assert_allclose(th, rth, atol=ATOL, rtol=0)
    assert_allclose(b, rb, atol=ATOL, rtol=0)
    th, b = delayed_horizon(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB, 5, tilt_new=m)
    rth, rb = ref_horizon(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB, 5, new=m)
    assert_allclose(th, rth, atol=ATOL, rtol=0)
    assert_allclose(b, rb, atol=ATOL, rtol=0)


@pytest.mark.parametrize("sensor", [
    SensorModel("first_order", delay_s=0.004, tau_s=0.2),
    SensorModel("second_order", delay_s=0.003, f0_hz=1.0, zeta=0.5),
    SensorModel("moving_average", delay_s=0.002, window_s=0.004),
], ids=lambda s: s.kind)
def test_model_matches_twin_on_a_realistic_mask(sensor):
    log, m = sim_log(sensor)
    th, b = model_kalman(log.tilt_deg, log.gyro_dps, log.dt_s, sensor, A1, QA, QB, tilt_new=m)
    rth, rb = ref_model(log.tilt_deg, log.gyro_dps, log.dt_s, sensor, A1, QA, QB, new=m)
    assert_allclose(th, rth, atol=ATOL, rtol=0)
    assert_allclose(b, rb, atol=ATOL, rtol=0)
