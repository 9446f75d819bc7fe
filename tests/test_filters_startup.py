"""The start-up window by the blocked scan, stopped at the proven gain switch (:mod:`tiltlog.filters._startup`):
its binary-powering sums against plain loops, the path is taken (every sample and a held pattern) and agrees with
the per-sample twins at 1e-9, and the closed-form window it replaces still agrees when the scan is refused."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

import tiltlog.filters._periodic as periodic
from filters_sim import simulate
from tiltlog.filters import delayed_horizon, kalman, model_kalman
from tiltlog.filters._startup import _at, _powers_table
from tiltlog.filters.reference import ref_horizon, ref_kf, ref_model
from tiltlog.sysid.model import SensorModel

ATOL = 1e-9
A1, QA, QB = 0.3, 1e-2, 1e-3


def test_powers_table_gives_the_power_and_the_observability_sum():
    rng = np.random.default_rng(4)
    A = 0.9 * np.linalg.qr(rng.normal(size=(3, 3)))[0] + 0.05 * rng.normal(size=(3, 3))
    O_per = rng.normal(size=(3, 3))
    O_per = O_per @ O_per.T
    table = _powers_table(A, O_per, 200)
    for n in (1, 2, 3, 7, 64, 101, 200):
        An, On = _at(table, n, 3)
        want_O = sum(np.linalg.matrix_power(A, m).T @ O_per @ np.linalg.matrix_power(A, m) for m in range(n))
        assert_allclose(An, np.linalg.matrix_power(A, n), rtol=1e-12, atol=1e-14)
        assert_allclose(On, want_O, rtol=1e-11, atol=1e-13)


@pytest.fixture
def scans(monkeypatch):
    """Lengths of the scanned start-up windows (None when the scan was refused)."""
    taken = []
    orig = periodic.scan_until_switch

    def spy(*a, **k):
        out = orig(*a, **k)
        taken.append(None if out is None else out[0].shape[0])
        return out

    monkeypatch.setattr(periodic, "scan_until_switch", spy)
    return taken


def check(got, want):
    assert_allclose(got[0], want[0], atol=ATOL, rtol=0)
    assert_allclose(got[1], want[1], atol=ATOL, rtol=0)


@pytest.mark.parametrize("update_hz", [None, 75])
def test_scan_path_taken_and_exact(scans, update_hz):
    log, _ = simulate(seed=11, fs=100.0, duration_s=200.0, sensor=SensorModel("none", delay_s=0.05),
                      update_hz=update_hz)
    n = log.n_samples
    got = delayed_horizon(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB, 5, tilt_new=log.tilt_new)
    check(got, ref_horizon(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB, 5, new=log.tilt_new))
    assert len(scans) == 1 and scans[0] is not None and 0 < scans[0] < n


def test_model_scan_path_exact(scans):
    log, _ = simulate(seed=12, fs=100.0, duration_s=200.0, sensor=SensorModel("none", delay_s=0.05))
    sensor = SensorModel("first_order", delay_s=0.05, tau_s=0.2)
    got = model_kalman(log.tilt_deg, log.gyro_dps, log.dt_s, sensor, A1, QA, QB)
    check(got, ref_model(log.tilt_deg, log.gyro_dps, log.dt_s, sensor, A1, QA, QB))
    assert scans and scans[0] is not None


def test_closed_form_window_when_the_scan_is_refused(monkeypatch):
    log, _ = simulate(seed=7, fs=100.0, duration_s=200.0, sensor=SensorModel("none", delay_s=0.05))
    refused = []

    def refuse(*a, **k):
        refused.append(1)
        return None

    monkeypatch.setattr(periodic, "scan_until_switch", refuse)
    got = kalman(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB)
    check(got, ref_kf(log.tilt_deg, log.gyro_dps, log.dt_s, A1, QA, QB))
    assert refused == [1]
