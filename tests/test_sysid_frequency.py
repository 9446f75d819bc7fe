"""Welch H1 against a digital filter of known response (scipy.signal.freqz as the oracle)."""

import numpy as np
import pytest
from scipy import signal

from tiltlog.log import Log
from tiltlog.sysid.frequency import measure_response
from tiltlog.sysid.signals import central_rate_gain, detect_saturation, good_runs, prepare


def _log(fs=100.0, n=30000, seed=0, reference="encoder"):
    rng = np.random.default_rng(seed)
    rate = signal.lfilter(*signal.butter(2, 5.0, fs=fs), rng.normal(0, 30, n))
    theta = np.cumsum(rate) / fs
    b, a = signal.butter(1, 0.5, fs=fs)  # the "sensor": a digital first-order low-pass
    tilt = signal.lfilter(b, a, theta)
    enc = theta if reference == "encoder" else None
    return Log.from_arrays(tilt, rate, fs, encoder_deg=enc), (b, a)


@pytest.mark.parametrize("reference", ["encoder", "gyro"])
def test_h1_matches_freqz(reference):
    log, (b, a) = _log(reference=reference)
    resp = measure_response(prepare(log), reference, shift_s=0.3)
    _, h = signal.freqz(b, a, worN=resp.f_hz, fs=log.sample_rate_hz)
    band = (resp.f_hz > 0.2) & (resp.f_hz < 4.0)
    if reference == "gyro":
        # theta = cumsum(gyro): the gyro is its backward difference, half a sample early
        h = h * np.exp(1j * np.pi * resp.f_hz / log.sample_rate_hz) / np.sinc(resp.f_hz / log.sample_rate_hz)
    np.testing.assert_allclose(resp.H[band], h[band], rtol=0.03, atol=0.005)
    assert np.all(resp.coherence[band] > 0.95)
    assert resp.n_segments >= 5


def test_central_rate_gain_is_the_central_difference():
    fs, f = 100.0, np.array([1.0, 10.0, 20.0])
    exact = np.sin(2 * np.pi * f / fs) * fs / (2 * np.pi * f)
    np.testing.assert_allclose(central_rate_gain(f, fs), exact, rtol=1e-12)


def test_saturation_detection_and_runs():
    # a 100 deg/s swing at 0.5 Hz sampled at 157 Hz (0.01 rad of phase per sample), clipped at 75
    g = np.sin(np.linspace(0, 20, 2000)) * 100
    clipped = np.clip(g, -75, 75)
    mask, level = detect_saturation(clipped, rate_hz=157.0)
    assert level == 75.0 and mask.sum() == np.sum(np.abs(g) >= 75)
    assert detect_saturation(g)[1] is None
    assert good_runs(np.array([1, 0, 0, 0, 1, 0, 0], bool), 2) == [(1, 4), (5, 7)]
