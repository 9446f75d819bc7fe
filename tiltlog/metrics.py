"""Errors of an estimate against the reference, and the bandwidth of an estimate.

The paper's Tables II-IV report the RMS and the maximal tilt error against the encoder,
"before" (the raw tilt sensor) and "after" (the fused estimate). The bandwidth claim
(0.16 Hz -> 6 Hz) is the -3 dB point of the estimate's frequency response against the
encoder; it is measured here with Welch's H1 estimate and is only trusted where the
motion excites it (coherence above a threshold).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from tiltlog.defaults import DEFAULT_SKIP_S
from tiltlog.sysid.spectra import auto_density, cross_density, segment_fft
from tiltlog.timebase import to_samples

__all__ = [
    "Window", "ErrorMetrics", "BandwidthEstimate", "BandwidthMeter", "evaluation_window", "error_metrics",
    "estimate_bandwidth", "StartupTransient", "startup_transient",
]



@dataclass(frozen=True)
class Window:
    """The evaluation window shared by all methods: samples ``start:stop`` (times in seconds)."""

    start: int
    stop: int
    start_s: float
    end_s: float

    @property
    def slice(self) -> slice:
        return slice(self.start, self.stop)


@dataclass(frozen=True)
class ErrorMetrics:
    """RMS and maximal absolute error of an estimate against the reference over a window, in degrees."""

    rms_deg: float
    max_deg: float
    mean_deg: float
    n_samples: int


@dataclass(frozen=True)
class BandwidthEstimate:
    """-3 dB bandwidth of an estimate against the reference.

    Attributes
    ----------
    bandwidth_hz : float
        The first frequency where ``|H|`` falls below ``1/sqrt(2)``; when it never does inside the
        trusted band, the top of that band (and ``lower_bound`` is True). Never a frequency above
        the band the log's motion excites (the meter's ``band_hz``): a crossing beyond it is not
        measured, so it reads ">= band top".
    lower_bound : bool
        True when the estimate still tracks at the top of the band the motion excites.
    band_top_hz : float
        Highest frequency with coherence above the threshold (inside the excited band, when given).
    """

    bandwidth_hz: float
    lower_bound: bool
    band_top_hz: float


def evaluation_window(n_samples: int, sample_rate_hz: float, skip_s: float = DEFAULT_SKIP_S) -> Window:
    """The window ``[skip_s, end)`` of a log of ``n_samples`` at ``sample_rate_hz``.

    Raises
    ------
    ValueError
        If ``skip_s`` is negative or leaves fewer than 2 samples.
    """
    if skip_s < 0 or not math.isfinite(skip_s):
        raise ValueError(f"--skip must be a finite number of seconds >= 0, got {skip_s}")
    start = to_samples(skip_s, sample_rate_hz)
    if n_samples - start < 2:
        raise ValueError(
            f"--skip {skip_s:g} s leaves no samples to evaluate (the log lasts {n_samples / sample_rate_hz:.3f} s)"
        )
    return Window(start, n_samples, start / sample_rate_hz, n_samples / sample_rate_hz)


#: Samples per block of :func:`error_metrics`' pass.
_BLOCK = 1 << 15


def error_metrics(theta_deg: np.ndarray, reference_deg: np.ndarray, window: Window | None = None) -> ErrorMetrics:
    """RMS / max / mean error of ``theta_deg`` against ``reference_deg`` over ``window``.

    Parameters
    ----------
    theta_deg, reference_deg : numpy.ndarray
        Estimate and reference on the same grid, degrees, shape (n,).
    window : Window, optional
        Samples to evaluate (default: all).
    """
    sl = window.slice if window is not None else slice(None)
    th = np.asarray(theta_deg, dtype=float)[sl]
    ref = np.asarray(reference_deg, dtype=float)[sl]
    if th.shape != ref.shape:
        raise ValueError(f"estimate and reference differ in shape: {th.shape} and {ref.shape}")
    # one pass, a block at a time: the error's temporaries stay in cache (a whole-log one is 29 MB at 1 h, 1 kHz)
    n, ss, total, hi, lo = 0, 0.0, 0.0, -math.inf, math.inf
    buf = np.empty(min(th.size, _BLOCK))
    for i0 in range(0, th.size, _BLOCK):
        e = np.subtract(th[i0:i0 + _BLOCK], ref[i0:i0 + _BLOCK], out=buf[: min(_BLOCK, th.size - i0)])
        finite = np.isfinite(e)
        if not finite.all():
            e = e[finite]
            if e.size == 0:
                continue
        n += e.size
        ss += float(np.dot(e, e))
        total += float(e.sum())
        hi, lo = max(hi, float(e.max())), min(lo, float(e.min()))
    if n == 0:
        return ErrorMetrics(math.nan, math.nan, math.nan, 0)
    return ErrorMetrics(rms_deg=math.sqrt(ss / n), max_deg=max(hi, -lo), mean_deg=total / n, n_samples=n)


class BandwidthMeter:
    """-3 dB bandwidth of estimates against one reference (Welch H1), the reference's spectra computed once.

    Parameters
    ----------
    reference_deg : numpy.ndarray
        The reference (encoder), degrees, shape (n,).
    sample_rate_hz : float
        Grid rate.
    window : Window, optional
        Samples to use.
    coherence_min : float
        Frequencies whose magnitude-squared coherence is below this are not trusted.
    segment_s : float
        Welch segment length in seconds (shortened for short logs).
    band_hz : tuple of float, optional
        The band the log's motion excites (the identification's ``excited_band_hz``): bins above
        its top are not trusted, however coherent (a vibration both channels see, quantisation), so
        no bandwidth beyond it is ever reported -- ">= its top" at most.
    """

    def __init__(self, reference_deg, sample_rate_hz, *, window=None, coherence_min=0.5, segment_s=20.0,
                 band_hz=None):
        self.band_top_hz = math.inf
        if band_hz is not None and len(band_hz) == 2 and math.isfinite(float(band_hz[1])) and float(band_hz[1]) > 0:
            self.band_top_hz = float(band_hz[1])
        self._sl = window.slice if window is not None else slice(None)
        # Decimate for speed (block means, the same for every estimate, so their ratio is unbiased):
        # to ~50 Hz, which resolves -3 dB points up to ~20 Hz (the gyro's 16 Hz caps any estimate).
        self._q = max(1, int(sample_rate_hz // 50))
        self.fs = sample_rate_hz / self._q
        x = self._decimate(np.asarray(reference_deg, dtype=float)[self._sl])
        self._ok = np.isfinite(x)
        x = x[self._ok]
        self.nperseg = int(min(segment_s * self.fs, max(16, x.size // 4)))
        self.coherence_min = coherence_min
        self._valid = x.size >= 32 and self.nperseg >= 16
        if self._valid:
            # the reference's segment transforms, once for every estimate measured against it
            self._X = segment_fft(signal.detrend(x), self.fs, self.nperseg)
            self.f, self._pxx = self._X.f_hz, auto_density(self._X)
            # An encoder's counts are quantisation noise, and where the motion is only a few counts
            # it is correlated with the signal (H1 then reads low however high the coherence):
            # bins must carry 100x the white-noise floor of one count, step^2 / 12 over fs / 2.
            u = np.unique(np.asarray(reference_deg, dtype=float)[self._sl][: 200_000])
            steps = np.diff(u)
            step = float(steps[steps > 0].min()) if np.any(steps > 0) else 0.0
            self.floor = step * step / 12.0 / (self.fs / 2.0) / self._q

    def _decimate(self, a: np.ndarray) -> np.ndarray:
        q = self._q
        if q == 1:
            return a
        return a[: a.size - a.size % q].reshape(-1, q).mean(axis=1)

    def measure(self, theta_deg: np.ndarray) -> BandwidthEstimate:
        """The -3 dB bandwidth of ``theta_deg`` (same grid as the reference)."""
        if not self._valid:
            return BandwidthEstimate(math.nan, False, math.nan)
        y = self._decimate(np.asarray(theta_deg, dtype=float)[self._sl])[self._ok]
        if not np.all(np.isfinite(y)):
            return BandwidthEstimate(math.nan, False, math.nan)
        Y = segment_fft(signal.detrend(y), self.fs, self.nperseg)
        f, pxx = self.f, self._pxx
        pxy, pyy = cross_density(self._X, Y), auto_density(Y)
        with np.errstate(divide="ignore", invalid="ignore"):
            mag = np.abs(pxy / pxx)
            coh = np.abs(pxy) ** 2 / (pxx * pyy)
        return _crossing(f, mag, np.where(pxx >= 100.0 * self.floor, coh, 0.0), self.coherence_min, self.band_top_hz)


def _crossing(f, mag, coh, coherence_min, band_top_hz: float = math.inf) -> BandwidthEstimate:
    # A bin is trusted where it is coherent, and inside the band the motion excites: the spacing of
    # Welch's bins may put the band's top between two of them, so the next bin above still counts.
    top = f[min(int(np.searchsorted(f, band_top_hz)), f.size - 1)] if math.isfinite(band_top_hz) else math.inf
    trusted = (coh >= coherence_min) & (f > 0) & np.isfinite(mag) & (f <= top)
    if not np.any(trusted):
        return BandwidthEstimate(math.nan, False, math.nan)
    idx = np.flatnonzero(trusted)
    band_top = float(f[idx[-1]])
    below = idx[mag[idx] < 1.0 / math.sqrt(2.0)]
    if below.size == 0:
        return BandwidthEstimate(band_top, True, band_top)
    k = int(below[0])
    # Interpolate the crossing between the previous trusted bin and this one (in log-magnitude).
    prev = idx[idx < k]
    if prev.size:
        j = int(prev[-1])
        m0, m1 = math.log(mag[j]), math.log(mag[k])
        target = math.log(1.0 / math.sqrt(2.0))
        frac = 0.0 if m0 == m1 else (m0 - target) / (m0 - m1)
        fc = float(f[j] + frac * (f[k] - f[j]))
    else:
        fc = float(f[k])
    return BandwidthEstimate(fc, False, band_top)


def estimate_bandwidth(
    theta_deg: np.ndarray,
    reference_deg: np.ndarray,
    sample_rate_hz: float,
    *,
    window: Window | None = None,
    coherence_min: float = 0.5,
    segment_s: float = 20.0,
    band_hz=None,
) -> BandwidthEstimate:
    """-3 dB point of the frequency response of ``theta_deg`` against ``reference_deg`` (Welch H1).

    One-shot form of :class:`BandwidthMeter` (use the meter to measure several estimates).
    """
    meter = BandwidthMeter(reference_deg, sample_rate_hz, window=window, coherence_min=coherence_min,
                           segment_s=segment_s, band_hz=band_hz)
    return meter.measure(theta_deg)


@dataclass(frozen=True)
class StartupTransient:
    """A start-up transient: the first ``head`` of the evaluation window holds most of a method's squared error.

    Attributes
    ----------
    start_s, end_s : float
        The head of the window (seconds): its first 10 % by default.
    fraction : float
        Its share of the window's squared error (0..1).
    rms_after_deg : float
        The RMS error over the rest of the window, degrees.
    """

    start_s: float
    end_s: float
    fraction: float
    rms_after_deg: float


def startup_transient(theta_deg: np.ndarray, reference_deg: np.ndarray, window: Window, dt_s: float,
                      head: float = 0.1, share: float = 0.5) -> StartupTransient | None:
    """The start-up transient of an estimate, or None: when the first ``head`` of ``window`` holds more
    than ``share`` of its squared error against ``reference_deg`` (NaN samples left out).

    In blocks of 65536 samples (no temporary of a log's length).
    """
    n = window.stop - window.start
    k = int(math.ceil(head * n))
    if n < 10 or k >= n:
        return None

    def sums(i0: int, i1: int) -> tuple[float, int]:
        ss, cnt = 0.0, 0
        for j in range(i0, i1, 1 << 16):
            d = theta_deg[j : min(i1, j + (1 << 16))] - reference_deg[j : min(i1, j + (1 << 16))]
            ok = np.isfinite(d)
            ss += float(np.dot(d[ok], d[ok]))
            cnt += int(ok.sum())
        return ss, cnt

    ss_head, _ = sums(window.start, window.start + k)
    ss_rest, n_rest = sums(window.start + k, window.stop)
    total = ss_head + ss_rest
    if not total > 0 or ss_head <= share * total:
        return None
    return StartupTransient(start_s=window.start_s, end_s=window.start_s + k * dt_s, fraction=ss_head / total,
                            rms_after_deg=math.sqrt(ss_rest / n_rest) if n_rest else math.nan)
