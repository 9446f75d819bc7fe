"""The engine's building blocks against plain computations: periodic steady state, batched solves,
and the closed-form transient over a long periodic pattern against the literal twin."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from tiltlog.filters.reference import ref_horizon, ref_mkf
from filters_sim import simulate
from tiltlog.filters import delayed_horizon, modified_kalman
from tiltlog.filters._periodic import periodic_reference
from tiltlog.filters._transient import solve_small
from tiltlog.filters._linear import discrete_noise_sum, riccati_step
from tiltlog.filters.angle_bias import angle_bias_model
from tiltlog.sysid.model import SensorModel


def test_periodic_reference_is_the_fixed_point_of_the_sequential_riccati():
    F, Q, H = angle_bias_model(0.01, 1e-3, 1e-4)
    pat = np.array([1, 1, 2])
    ref = periodic_reference(F, Q, H, 0.3, pat)
    P = np.diag([0.3, 1.0])
    for _ in range(4000):                           # plain sequential Riccati, many periods
        for r, g in enumerate(pat):
            if _ == 3999:
                assert_allclose(P, ref["P"][r], rtol=1e-10, atol=1e-14)
            P, K, S = riccati_step(P, H, 0.3)
            Fg = np.linalg.matrix_power(F, int(g))
            P = Fg @ P @ Fg.T + discrete_noise_sum(F, Q, int(g))


def test_solve_small_matches_lapack():
    rng = np.random.default_rng(1)
    for dim in (2, 3, 4):
        M = rng.normal(size=(500, dim, dim)) + 3 * np.eye(dim)
        rhs = rng.normal(size=(500, dim, 2))
        assert_allclose(solve_small(M, rhs), np.linalg.solve(M, rhs), rtol=1e-10, atol=1e-12)


def test_transient_then_periodic_fast_path_matches_twin():
    """75 Hz held on 100 Hz with a slow bias mode: the closed-form transient ends inside the log."""
    log, _ = simulate(seed=3, fs=100.0, duration_s=30.0, sensor=SensorModel("none", delay_s=0.05), update_hz=75)
    qa, qb = 1e-2, 1e-3
    th, b = delayed_horizon(log.tilt_deg, log.gyro_dps, log.dt_s, 0.3, qa, qb, 5, tilt_new=log.tilt_new)
    rth, rb = ref_horizon(log.tilt_deg, log.gyro_dps, log.dt_s, 0.3, qa, qb, 5, new=log.tilt_new)
    assert_allclose(th, rth, atol=1e-9, rtol=0)
    assert_allclose(b, rb, atol=1e-9, rtol=0)
    th, b = modified_kalman(log.tilt_deg, log.gyro_dps, log.dt_s, 0.3, qa, qb, 7, A2_deg2=3.0)
    rth, rb = ref_mkf(log.tilt_deg, log.gyro_dps, log.dt_s, 0.3, qa, qb, 7, A2=3.0)
    assert_allclose(th, rth, atol=1e-9, rtol=0)
    assert_allclose(b, rb, atol=1e-9, rtol=0)


@pytest.mark.parametrize("block", [1, 7, 64, 1 << 15])
def test_add_linear_in_blocks_is_the_whole_log_expression_exactly(block, monkeypatch):
    """Blocks of whole updates (one update's run may be longer than a block) give the same bits."""
    import tiltlog.filters._fill as fill

    monkeypatch.setattr(fill, "_BLOCK", block)
    rng = np.random.default_rng(block)
    n = 5000
    gaps = rng.choice([1, 2, 3, 13, 400], size=n)              # a few long holds
    idx = np.cumsum(gaps)
    idx = idx[idx < n] + 11                                     # the first update after the start
    idx = idx[idx < n]
    alpha, beta = rng.normal(size=idx.size), rng.normal(size=idx.size)
    f01 = -0.001234
    angle0, bias0 = rng.normal(size=n), rng.normal(size=n)
    angle, bias = angle0.copy(), bias0.copy()
    fill.add_linear(angle, bias, alpha, beta, idx, f01)
    counts = np.diff(np.append(idx, n))
    r = np.arange(idx[0], n) - np.repeat(idx, counts)
    want_b = np.repeat(beta, counts)
    want_a = angle0.copy()
    want_a[idx[0]:] += r * f01 * want_b + np.repeat(alpha, counts)
    np.testing.assert_array_equal(angle, want_a)
    np.testing.assert_array_equal(bias[idx[0]:], want_b)
    np.testing.assert_array_equal(bias[: idx[0]], bias0[: idx[0]])   # untouched before the first update
