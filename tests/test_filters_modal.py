"""The decoupled modal sections of the every-sample steady filter (tiltlog.filters._modal) against a plain loop,
and the engine taking them (and falling back to the coupled Schur sections) with the same answer."""

import numpy as np
import pytest
import scipy.linalg
from numpy.testing import assert_allclose

import tiltlog.filters._modal as modal
from filters_sim import simulate
from tiltlog.filters import delayed_horizon, model_kalman
from tiltlog.filters._modal import ModalRun, _decoupling
from tiltlog.filters._periodic import _schur_blocks
from tiltlog.filters.reference import ref_model
from tiltlog.sysid.model import SensorModel


def _schur(seed, dim):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((dim, dim))
    A *= 0.97 / np.abs(np.linalg.eigvals(A)).max()          # stable, with complex pairs for these seeds
    T, Z, _ = scipy.linalg.schur(A, output="real", sort=lambda re, im: im == 0.0)
    return T, _schur_blocks(T)


@pytest.mark.parametrize("seed, dim", [(0, 3), (1, 4), (5, 4), (3, 2)])
def test_modal_run_is_the_recursion(seed, dim):
    T, blocks = _schur(seed, dim)
    assert blocks is not None
    rng = np.random.default_rng(seed + 100)
    c, y0 = rng.standard_normal(dim), rng.standard_normal(dim)
    d = rng.standard_normal(500)
    run = ModalRun.build(T, blocks, c, d, y0)
    assert run is not None
    y, want = y0, np.empty((500, dim))
    for m in range(500):
        y = T @ y + c * d[m]
        want[m] = y
    W = rng.standard_normal((2, dim))
    assert_allclose(run.outputs(W, 500), W @ want.T, rtol=0, atol=1e-12 * np.abs(want).max())
    assert_allclose(run.state(317), want[317], rtol=0, atol=1e-12 * np.abs(want).max())
    assert_allclose(run.outputs(W, 40), (W @ want.T)[:, :40], rtol=0, atol=1e-12 * np.abs(want).max())


def test_decoupling_diagonalises_and_refuses_near_repeated_poles():
    T, blocks = _schur(1, 4)
    S = _decoupling(T, blocks)
    D = np.zeros_like(T)
    for i, sz in blocks:
        D[i:i + sz, i:i + sz] = T[i:i + sz, i:i + sz]
    assert_allclose(T @ S, S @ D, atol=1e-13)
    near = np.array([[0.9, 5.0], [0.0, 0.9 + 1e-9]])         # nearly equal poles, strong coupling
    assert _decoupling(near, [(0, 1), (1, 1)]) is None


@pytest.fixture(scope="module")
def log():
    lg, _ = simulate(seed=3, fs=100.0, duration_s=120.0, sensor=SensorModel("none", delay_s=0.05))
    assert lg.tilt_new.all()
    return lg


@pytest.mark.parametrize("sensor", [SensorModel("first_order", delay_s=0.05, tau_s=0.2),
                                    SensorModel("second_order", delay_s=0.03, f0_hz=1.0, zeta=0.5)],
                         ids=["first_order", "second_order"])
def test_engine_takes_the_modal_sections_and_the_fallback_agrees(log, sensor, monkeypatch):
    args = (log.tilt_deg, log.gyro_dps, log.dt_s, sensor, 0.3, 1e-2, 1e-3)
    built = []
    orig = ModalRun.build

    def spy(*a, **k):
        run = orig(*a, **k)
        built.append(run is not None)
        return run

    monkeypatch.setattr(ModalRun, "build", spy)
    got = model_kalman(*args)
    assert built == [True]
    want = ref_model(*args)
    assert_allclose(got[0], want[0], atol=1e-9, rtol=0)
    assert_allclose(got[1], want[1], atol=1e-9, rtol=0)
    monkeypatch.setattr(modal, "MAX_COND", 0.0)           # every decoupling refused: the coupled sections
    coupled = model_kalman(*args)
    assert built == [True, False]
    assert_allclose(coupled[0], got[0], atol=1e-11, rtol=0)
    assert_allclose(coupled[1], got[1], atol=1e-11, rtol=0)


def test_held_tilt_keeps_the_coupled_sections(monkeypatch):
    lg, _ = simulate(seed=4, fs=100.0, duration_s=60.0, sensor=SensorModel("none", delay_s=0.05), update_hz=75)
    built = []
    monkeypatch.setattr(ModalRun, "build", lambda *a, **k: built.append(1))
    delayed_horizon(lg.tilt_deg, lg.gyro_dps, lg.dt_s, 0.3, 1e-2, 1e-3, 3, tilt_new=lg.tilt_new)
    assert built == []                                      # three phases: no modal run asked for
