"""On simulated rigs: paper beats tilt and gyro; model (true sensor) beats paper (default parameters)."""


import numpy as np
import pytest

from filters_sim import simulate
from tiltlog.filters import default_params, run_method
from tiltlog.sysid.model import SensorModel

CASES = [
    (100.0, SensorModel("first_order", delay_s=0.3, tau_s=0.5), None),
    (100.0, SensorModel("first_order", delay_s=0.2, tau_s=0.3), 75.0),
    (1000.0, SensorModel("second_order", delay_s=0.1, f0_hz=0.3, zeta=0.7), 75.0),
    (200.0, SensorModel("moving_average", delay_s=0.05, window_s=0.6), 75.0),
    (500.0, SensorModel("none", delay_s=0.25), 50.0),
    (100.0, SensorModel("second_order", delay_s=0.4, f0_hz=0.5, zeta=0.5), None),
]


def rms(est, log, skip_s=10.0):
    sl = slice(int(skip_s * log.sample_rate_hz), None)
    return float(np.sqrt(np.mean((est.theta_deg[sl] - log.truth_deg[sl]) ** 2)))


@pytest.mark.parametrize("fs, sensor, update_hz", CASES, ids=lambda c: str(c))
def test_paper_beats_raw_and_model_beats_paper(fs, sensor, update_hz):
    log, _ = simulate(seed=21, fs=fs, duration_s=60.0, sensor=sensor, update_hz=update_hz)
    p = default_params(log, sensor=sensor)          # delay = the group delay, as the lead sets it
    r = {m: rms(run_method(m, log, p, sensor=sensor), log) for m in ("tilt", "gyro", "paper", "model")}
    assert r["paper"] < r["tilt"] and r["paper"] < r["gyro"], r
    assert r["model"] < r["paper"], r
