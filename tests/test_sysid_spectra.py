"""Welch spectra from one FFT per signal, and the saturation mask's dilation, against scipy as the oracle."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage, signal

from tiltlog.sysid.signals import _decimate, _decimate_all, _touched
from tiltlog.sysid.spectra import auto_density, cross_density, segment_fft


@pytest.mark.parametrize(
    "n, nperseg, detrend",
    [(1000, 100, "constant"), (1001, 101, "constant"), (5000, 800, "linear"), (20_011, 1000, "constant"),
     (100, 100, "constant"), (150, 100, "linear")],
)
def test_densities_equal_scipy_welch_and_csd(n, nperseg, detrend):
    rng = np.random.default_rng(n)
    x = rng.normal(size=n).cumsum()
    y = np.convolve(x, [0.3, 0.5, 0.2], "same") + rng.normal(size=n)
    X, Y = segment_fft(x, 50.0, nperseg, detrend), segment_fft(y, 50.0, nperseg, detrend)
    kw = dict(fs=50.0, nperseg=nperseg, detrend=detrend)
    f, pxy = signal.csd(x, y, **kw)
    np.testing.assert_array_equal(X.f_hz, f)
    np.testing.assert_allclose(cross_density(X, Y), pxy, rtol=1e-12, atol=1e-12 * np.abs(pxy).max())
    np.testing.assert_allclose(auto_density(X), signal.welch(x, **kw)[1], rtol=1e-12)
    np.testing.assert_allclose(auto_density(Y), signal.welch(y, **kw)[1], rtol=1e-12)
    assert X.n_segments == (n - nperseg // 2) // (nperseg - nperseg // 2)


def test_segment_fft_refuses_a_short_signal():
    with pytest.raises(ValueError, match="at least one segment"):
        segment_fft(np.zeros(10), 100.0, 16)


@pytest.mark.parametrize("n", [1, 37, 1000, 12_345])
@pytest.mark.parametrize("q", [1, 3, 10])
@pytest.mark.parametrize("p", [0.0, 0.002, 0.3])
def test_touched_is_a_binary_dilation_sampled(n, q, p):
    rng = np.random.default_rng(n * 31 + q)
    sat = rng.random(n) < p
    sat[-1] = bool(rng.random() < 0.5)
    reach, m = 10 * q + 1, -(-n // q)
    want = ndimage.binary_dilation(sat, structure=np.ones(2 * reach + 1, dtype=bool))[::q][:m]
    np.testing.assert_array_equal(_touched(sat, reach, q, m), want)


def test_threaded_decimation_gives_the_same_channels(monkeypatch):
    import tiltlog.sysid.signals as signals

    rng = np.random.default_rng(5)
    chans = [rng.normal(size=30_000), None, rng.normal(size=30_000)]
    monkeypatch.setattr(signals, "_THREADED_SAMPLES", 1)
    got = _decimate_all(chans, 10)
    assert got[1] is None
    for g, c in zip((got[0], got[2]), (chans[0], chans[2])):
        np.testing.assert_array_equal(g, _decimate(c, 10))
