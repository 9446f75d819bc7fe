"""Correlation delay: analytic pure delays (integer and fractional), against encoder and gyro."""

import numpy as np
import pytest

from tiltlog.errors import NotIdentifiable
from tiltlog.log import Log
from tiltlog.sysid.delay import estimate_delay
from tiltlog.sysid.identify import identify
from tiltlog.sysid.signals import prepare


def _broadband_angle(n, fs, seed, f_hi=3.0):
    """Band-limited random angle (deg), periodic, built in the frequency domain."""
    rng = np.random.default_rng(seed)
    f = np.fft.rfftfreq(n, 1 / fs)
    spec = (rng.normal(size=f.size) + 1j * rng.normal(size=f.size)) / (1 + (f / f_hi) ** 8) / np.maximum(f, 0.05)
    spec[0] = 0
    x = np.fft.irfft(spec, n)
    return 10 * x / x.std(), f, spec


def _delayed(spec, f, n, delay_s):
    x = np.fft.irfft(spec * np.exp(-2j * np.pi * f * delay_s), n)
    return x


@pytest.mark.slow
@pytest.mark.parametrize("fs, delay_samples", [(100.0, 37), (500.0, 37), (200.0, 12.4)])
def test_pure_delay_is_found_against_the_encoder(fs, delay_samples):
    n = int(120 * fs)
    theta, f, spec = _broadband_angle(n, fs, seed=1)
    scale = theta.std() / np.fft.irfft(spec, n).std()
    tilt = _delayed(spec, f, n, delay_samples / fs) * scale
    tilt = np.round((tilt + np.random.default_rng(9).normal(0, 0.05, n)) / 0.1) * 0.1  # real tilts are noisy
    log = Log.from_arrays(tilt, np.gradient(theta) * fs, fs, encoder_deg=np.round(theta / 0.01) * 0.01)
    est = estimate_delay(prepare(log), "encoder", fs)
    assert est.delay_s * fs == pytest.approx(delay_samples, abs=0.25)  # parabola on the ~100 Hz grid
    assert est.delay_samples == round(delay_samples)
    assert est.quality > 0.95 and est.sign == 1 and est.reference == "encoder"
    ident = identify(log)  # a pure delay: the fit finds no lag and the same delay
    assert ident.model.kind == "none"
    assert ident.delay_s * fs == pytest.approx(delay_samples, abs=0.2)
    assert ident.bandwidth_hz > 3.0


def test_pure_delay_is_found_against_a_biased_gyro():
    fs, n = 200.0, 24000
    theta, f, spec = _broadband_angle(n, fs, seed=2)
    scale = theta.std() / np.fft.irfft(spec, n).std()
    tilt = _delayed(spec, f, n, 0.2) * scale
    rate = np.fft.irfft(spec * 2j * np.pi * f, n) * scale
    log = Log.from_arrays(tilt, rate + 2.5, fs)
    est = estimate_delay(prepare(log), "gyro", fs)
    assert est.delay_s == pytest.approx(0.2, abs=0.5 / fs)


def test_flipped_tilt_gives_negative_sign():
    fs, n = 100.0, 12000
    theta, f, spec = _broadband_angle(n, fs, seed=3)
    scale = theta.std() / np.fft.irfft(spec, n).std()
    log = Log.from_arrays(-_delayed(spec, f, n, 0.1) * scale, np.gradient(theta) * fs, fs, encoder_deg=theta)
    est = estimate_delay(prepare(log), "encoder", fs)
    assert est.sign == -1 and est.delay_s == pytest.approx(0.1, abs=0.005)


def test_constant_reference_raises():
    n = 6000
    log = Log.from_arrays(np.linspace(0, 1, n), np.zeros(n), 100.0, encoder_deg=np.zeros(n))
    with pytest.raises(NotIdentifiable, match="encoder"):
        estimate_delay(prepare(log), "encoder", 100.0)
