"""The engine's building blocks against plain computations: periodic steady state, batched solves,
and the closed-form transient over a long periodic pattern against the literal twin."""

import numpy as np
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
