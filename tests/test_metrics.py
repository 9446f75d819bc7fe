"""Metrics: errors over the shared window, and -3 dB bandwidth against scipy-filtered signals of known cutoff."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import signal

from tiltlog.metrics import error_metrics, estimate_bandwidth, evaluation_window


def _broadband(n, fs, seed, f_hi=15.0):
    rng = np.random.default_rng(seed)
    b, a = signal.butter(4, f_hi / (fs / 2))
    return signal.lfilter(b, a, rng.normal(size=n)) * 20.0


def test_error_metrics_known_values():
    ref = np.zeros(10)
    est = np.array([0, 0, 1, -1, 1, -1, 1, -1, 3, -3], dtype=float)
    w = evaluation_window(10, 1.0, skip_s=2.0)
    m = error_metrics(est, ref, w)
    assert m.n_samples == 8
    assert_allclose(m.rms_deg, math.sqrt((6 * 1 + 2 * 9) / 8), rtol=1e-12)
    assert m.max_deg == 3.0
    assert_allclose(m.mean_deg, 0.0, atol=1e-15)


def test_evaluation_window_rejects_skip_past_end():
    with pytest.raises(ValueError, match="leaves no samples"):
        evaluation_window(100, 100.0, skip_s=5.0)
    with pytest.raises(ValueError):
        evaluation_window(100, 100.0, skip_s=-1.0)


@pytest.mark.parametrize("fc_hz", [0.5, 2.0, 6.0])
@pytest.mark.parametrize("fs", [100.0, 1000.0])
def test_bandwidth_of_first_order_lowpass(fc_hz, fs):
    x = _broadband(int(300 * fs), fs, seed=int(fc_hz * 10 + fs))
    # Exact discrete first-order low-pass (impulse invariant), cutoff fc_hz.
    a1 = math.exp(-2 * math.pi * fc_hz / fs)
    y = signal.lfilter([1 - a1], [1, -a1], x)
    bw = estimate_bandwidth(y, x, fs)
    assert not bw.lower_bound
    assert_allclose(bw.bandwidth_hz, fc_hz, rtol=0.1)


def test_bandwidth_of_a_perfect_estimate_is_a_lower_bound():
    fs = 100.0
    x = _broadband(30000, fs, seed=3, f_hi=8.0)
    bw = estimate_bandwidth(x + 0.001 * np.random.default_rng(1).normal(size=x.size), x, fs)
    assert bw.lower_bound
    assert bw.bandwidth_hz >= 8.0


def test_bandwidth_of_the_integrated_gyro_on_a_swing_is_only_a_lower_bound():
    # On a pendulum swing the encoder moves by only a few counts above ~2 Hz; there H1 reads low
    # although the gyro (16 Hz) tracks. Those bins are below 100x the one-count noise floor and must
    # not give a -3 dB point: the answer is ">= the top of the excited band".
    from tiltlog.filters import FilterParams, run_method
    from tiltlog.simulate import RigConfig, simulate

    log = simulate(RigConfig(profile="swing", duration_s=60.0, seed=0)).to_log()
    est = run_method("gyro", log, FilterParams(gyro_lag_s=0.00995)).theta_deg
    bw = estimate_bandwidth(est, log.encoder_deg, log.sample_rate_hz, window=evaluation_window(log.n_samples, 100.0))
    assert bw.lower_bound
    assert 1.0 < bw.bandwidth_hz < 8.0
