"""Welch spectra from one FFT per signal: auto and cross densities that share their segment transforms.

:func:`scipy.signal.welch` and :func:`scipy.signal.csd` transform a signal again for every spectrum
they are asked for; an H1 estimate needs ``Pxx``, ``Pyy`` and ``Pxy`` (six segment transforms where
two do), and a bandwidth meter measuring eight estimates against one reference transforms the
reference sixteen times. :func:`segment_fft` transforms the segments of one signal once;
:func:`cross_density` and :func:`auto_density` combine them.

Conventions are scipy's defaults, so the results equal ``welch`` / ``csd`` to rounding: periodic
Hann window, segments of ``nperseg`` overlapping by ``nperseg // 2`` (a last partial segment is
dropped), each segment detrended (``"constant"``: its mean; ``"linear"``: its least-squares line)
before the window, one-sided density scaling ``1 / (fs sum(w^2))`` doubled except at 0 Hz and
Nyquist, the mean over segments, and ``Pxy = mean(conj(X) Y)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy import signal

__all__ = ["SegmentFFT", "segment_fft", "cross_density", "auto_density"]


@dataclass(frozen=True, eq=False)
class SegmentFFT:
    """The windowed FFTs of the Welch segments of one signal.

    Attributes
    ----------
    f_hz : numpy.ndarray
        One-sided frequencies, shape (k,).
    X : numpy.ndarray
        Complex FFT of each detrended, windowed segment, shape (n_segments, k), already scaled so
        that ``mean(conj(X) X)`` (doubled off 0 Hz and Nyquist) is a density per Hz.
    n_segments : int
    nperseg : int
    """

    f_hz: np.ndarray
    X: np.ndarray
    n_segments: int
    nperseg: int


def segment_fft(x: np.ndarray, fs: float, nperseg: int, detrend: str = "constant") -> SegmentFFT:
    """Transform the Welch segments of ``x`` once.

    Parameters
    ----------
    x : numpy.ndarray
        The signal, shape (n,), ``n >= nperseg``.
    fs : float
        Its rate in Hz.
    nperseg : int
        Segment length in samples.
    detrend : {"constant", "linear"}
        What each segment loses before the window.

    Returns
    -------
    SegmentFFT

    Raises
    ------
    ValueError
        When ``x`` is shorter than one segment or ``detrend`` is unknown.
    """
    x = np.asarray(x, dtype=float)
    nperseg = int(nperseg)
    if nperseg < 2 or x.size < nperseg:
        raise ValueError(f"need at least one segment of {nperseg} samples, got {x.size}")
    hop = nperseg - nperseg // 2
    n_seg = (x.size - nperseg // 2) // hop
    segs = sliding_window_view(x, nperseg)[::hop][:n_seg]
    if detrend == "constant":
        segs = segs - segs.mean(axis=1, keepdims=True)
    elif detrend == "linear":
        segs = signal.detrend(segs, type="linear", axis=-1)
    else:
        raise ValueError(f"detrend must be 'constant' or 'linear', not {detrend!r}")
    win = _hann(nperseg)
    X = np.fft.rfft(segs * win, axis=1)
    X *= np.sqrt(1.0 / (fs * float(np.sum(win * win))))
    return SegmentFFT(np.fft.rfftfreq(nperseg, 1.0 / fs), X, int(n_seg), nperseg)


@lru_cache(maxsize=16)
def _hann(nperseg: int) -> np.ndarray:
    """The periodic Hann window (read-only: it is shared), shape (nperseg,)."""
    win = signal.get_window("hann", nperseg)
    win.flags.writeable = False
    return win


def _one_sided(p: np.ndarray, nperseg: int) -> np.ndarray:
    p[1 : -1 if nperseg % 2 == 0 else None] *= 2
    return p


def cross_density(a: SegmentFFT, b: SegmentFFT) -> np.ndarray:
    """``Pab`` (as ``scipy.signal.csd(a, b)``), complex, shape (k,)."""
    if a.X.shape != b.X.shape:
        raise ValueError("the two signals' segments differ in number or length")
    return _one_sided(np.mean(np.conj(a.X) * b.X, axis=0), a.nperseg)


def auto_density(a: SegmentFFT) -> np.ndarray:
    """``Paa`` (as ``scipy.signal.welch(a)``), real, shape (k,)."""
    X = a.X
    return _one_sided(np.mean(X.real * X.real + X.imag * X.imag, axis=0), a.nperseg)
