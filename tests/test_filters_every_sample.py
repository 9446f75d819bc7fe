"""Every-sample tilt updates (an accelerometer tilt logged at full rate) == the per-sample twins, to 1e-9 deg,
on logs long enough that the engine stops the closed-form start-up transient once the gains have converged
(:class:`tiltlog.filters._transient.GainSwitch`) and only propagates its correction from there.

Every case asserts that this switch was taken, so the test fails if the path silently stops being used.
"""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import tiltlog.filters._periodic as periodic
from tiltlog.filters.reference import ref_horizon, ref_kf, ref_mkf, ref_model, ref_paper
from filters_sim import simulate
from tiltlog.filters import delayed_horizon, kalman, model_kalman, modified_kalman, paper_scheme
from tiltlog.filters._transient import GainSwitch
from tiltlog.sysid.model import SensorModel

ATOL = 1e-9
A1, QA, QB = 0.3, 1e-2, 1e-3        # gains converge within ~100 s at 100 Hz: the switch comes inside the log


@pytest.fixture(scope="module")
def log():
    lg, _ = simulate(seed=7, fs=100.0, duration_s=200.0, sensor=SensorModel("none", delay_s=0.05))
    assert lg.tilt_new.all()
    return lg


@pytest.fixture
def switches(monkeypatch):
    """Updates at which the gain switch was taken (one entry per engine run that took it)."""
    taken = []
    orig = periodic.free_response

    def spy(Phi_per, delta, W, nblocks):
        taken.append(nblocks)
        return orig(Phi_per, delta, W, nblocks)

    monkeypatch.setattr(periodic, "free_response", spy)
    return taken


def check(got, want):
    assert_allclose(got[0], want[0], atol=ATOL, rtol=0)
    assert_allclose(got[1], want[1], atol=ATOL, rtol=0)


def test_kf(log, switches):
    got = kalman(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB)
    check(got, ref_kf(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB))
    assert len(switches) == 1


@pytest.mark.parametrize("N", [0, 5, pytest.param(37, marks=pytest.mark.slow)])
def test_horizon(log, switches, N):
    got = delayed_horizon(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB, N)
    check(got, ref_horizon(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB, N))
    assert len(switches) == 1


# (sensor, switch taken): the lightly damped lag (zeta 0.3) makes the bound's constants large; the closed-form
# window, checking the bound at a few chunk ends, ended before proving the switch, the scan's start-up search
# (tiltlog.filters._startup, every period) proves it inside that window
SENSORS = [
    (SensorModel("first_order", delay_s=0.05, tau_s=0.2), True),
    (SensorModel("second_order", delay_s=0.03, f0_hz=1.0, zeta=0.7), True),
    (SensorModel("second_order", delay_s=0.0, f0_hz=2.0, zeta=0.3), True),
    pytest.param(SensorModel("moving_average", delay_s=0.04, window_s=0.1), True, marks=pytest.mark.slow),
    (SensorModel("none", delay_s=0.05), True),
]


@pytest.mark.parametrize("sensor, switched", SENSORS, ids=lambda s: getattr(s, "kind", str(s)))
def test_model(log, switches, sensor, switched):
    got = model_kalman(log.tilt_deg, log.gyro_dps, log.dt_s, sensor, A1, QA, QB)
    check(got, ref_model(log.tilt_deg, log.gyro_dps, log.dt_s, sensor, A1, QA, QB))
    assert len(switches) == int(switched)


@pytest.mark.parametrize("A2", [math.inf, pytest.param(2.0, marks=pytest.mark.slow)])
def test_mkf_and_paper(log, switches, A2):
    N = 4
    got = modified_kalman(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB, N, A2_deg2=A2)
    check(got, ref_mkf(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB, N, A2=A2))
    got = paper_scheme(log.tilt_deg, log.gyro_dps, log.dt_s, 1.0, A1, QA, QB, N, A2_deg2=A2)
    check(got, ref_paper(log.tilt_deg, log.gyro_dps, log.dt_s, 1.0, A1, QA, QB, N, A2=A2))
    if math.isinf(A2):          # the decimated KF runs on the engine (constant gap N); finite A2 has its own path
        assert len(switches) == 2


def test_held_pattern_takes_the_switch_too(switches):
    """75 Hz held on 100 Hz (gaps 1, 1, 2): the switch works per period."""
    lg, _ = simulate(seed=8, fs=100.0, duration_s=200.0, sensor=SensorModel("none", delay_s=0.05), update_hz=75)
    got = delayed_horizon(lg.tilt_deg, lg.gyro_dps, lg.dt_s, A1, QA, QB, 3, tilt_new=lg.tilt_new)
    check(got, ref_horizon(lg.tilt_deg, lg.gyro_dps, lg.dt_s, A1, QA, QB, 3, new=lg.tilt_new))
    assert len(switches) == 1


def test_the_bound_is_not_met_while_the_gains_still_move(log):
    """Right after the start the bound is far above the tolerance; the switch does not come early."""
    from tiltlog.filters._engine import prior_at
    from tiltlog.filters._periodic import periodic_reference
    from tiltlog.filters.angle_bias import angle_bias_model

    F, Q, H = angle_bias_model(log.dt_s, QA, QB)
    pat = np.array([1])
    ref = periodic_reference(F, Q, H, A1, pat)
    P0 = prior_at(F, Q, np.diag([A1, 1.0]), 0)
    D0 = P0 - ref["P"][0]
    Ab = ref["Ab"][0]
    d = log.tilt_deg - log.tilt_deg[0]
    Ap = [ref["IKH"][0] @ ref["Fg"][0]]
    sw = GainSwitch.build(d, ref, D0, [np.eye(2), Ab], Ap, np.zeros(2), H, A1, np.eye(2))
    assert sw is not None
    assert sw.bound(np.eye(2), D0, np.ones(2)) > 1.0
    tiny = np.linalg.matrix_power(Ab, 20000)
    assert sw.bound(tiny, D0, np.ones(2)) < 1e-12
