"""The shipped per-sample composition (tiltlog.filters.reference_inputs.ref_method) == run_method, to 1e-9 deg.

With every input correction on: a clipping gyro rebuilt, its lag undone, the dynamic acceleration taken out
(model), on a periodic and an irregular tilt-update pattern.
"""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

from filters_sim import simulate
from tiltlog.filters import FilterParams, run_method
from tiltlog.filters.reference_inputs import ref_compensate_gyro_lag, ref_method, ref_remove_dynamic_acceleration
from tiltlog.filters.inputs import compensate_gyro_lag, remove_dynamic_acceleration
from tiltlog.sysid.model import SensorModel

SENSORS = {
    "first_order": SensorModel("first_order", delay_s=0.05, tau_s=0.1, accel_s2=0.004),
    "second_order": SensorModel("second_order", delay_s=0.04, f0_hz=1.5, zeta=0.7, accel_s2=0.004),
    "moving_average": SensorModel("moving_average", delay_s=0.05, window_s=0.08, accel_s2=0.004),
}


def clipping_log(sensor, update_hz, seed=4, rail=28.0):
    log, _ = simulate(seed=seed, fs=100.0, duration_s=5.0, sensor=sensor, update_hz=update_hz, amp_deg=8.0)
    return dataclasses.replace(log, gyro_dps=np.clip(log.gyro_dps, -rail, rail)), rail


@pytest.mark.parametrize("kind", sorted(SENSORS))
@pytest.mark.parametrize("update_hz", [None, 37.0])
@pytest.mark.parametrize("gyro_scale", [1.0, 0.9])
def test_ref_method_equals_run_method_with_every_correction(kind, update_hz, gyro_scale):
    sensor = SENSORS[kind]
    log, rail = clipping_log(sensor, update_hz)
    assert np.any(np.abs(log.gyro_dps) >= rail)          # the rebuild has work to do
    p = FilterParams(A1_deg2=0.3, q_angle_deg2=1e-4, q_bias_dps2=1e-6, delay_samples=7, A2_deg2=2.0,
                     gyro_lag_s=0.01, gyro_range_dps=rail, gyro_scale=gyro_scale)
    methods = ["model"] if kind != "first_order" else ["gyro", "cf", "kf", "mkf", "paper", "horizon", "model"]
    for name in methods:
        fast = run_method(name, log, p, sensor=sensor).theta_deg
        lit = ref_method(name, log.tilt_deg, log.gyro_dps, log.tilt_new, log.dt_s, p, sensor)
        assert_allclose(fast, lit, rtol=0, atol=1e-9, err_msg=name)


def test_input_correction_twins():
    sensor = SENSORS["second_order"]
    log, _ = clipping_log(sensor, None)
    rate = compensate_gyro_lag(log.gyro_dps, log.dt_s, 0.012)
    assert_allclose(ref_compensate_gyro_lag(log.gyro_dps, log.dt_s, 0.012), rate, rtol=0, atol=1e-12)
    for s in SENSORS.values():
        assert_allclose(ref_remove_dynamic_acceleration(log.tilt_deg, rate, log.dt_s, s),
                        remove_dynamic_acceleration(log.tilt_deg, rate, log.dt_s, s), rtol=0, atol=1e-9)
