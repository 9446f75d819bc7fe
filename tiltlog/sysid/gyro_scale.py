"""The gyro's scale against the encoder, from integrated increments: ``int gyro dt = scale * d(encoder) + bias dt``.

A real MPU6050 rig read 0.89-0.92 of the encoder's rate: an integrated gyro then loses a tenth
of every swing, which the sensor model has no place for. A real reference is not always a
clean encoder, though: a motion-capture angle logged at the IMU's rows arrives in irregular
steps (5-156 ms) and is held in between. Differentiating such a reference puts the steps' noise
into the regressor, and a least-squares slope on a noisy regressor is biased towards 0 (read
0.52-0.89 on a rig whose integrated gyro matched the reference's swing within 1-4 %).

So the scale is estimated on *increments*: the log is cut into windows of about a quarter of
the motion's characteristic period (:func:`window_s`), each window starting and ending on a
*fresh* reference sample (one whose value just changed: a held value is as old as its hold,
a fresh one at most a row old), and the gyro integrated over each window is regressed on the
reference's change over it::

    int_a^b gyro dt = scale * (enc(b) - enc(a)) + c * (gyro(b) - gyro(a)) + (b - a) * (bias + drift * t)

The gyro's identified first-order lag is undone exactly on the increments (``lag * (gyro(b) -
gyro(a))`` added to the integral). The ``c`` term takes the remaining relative delay of gyro and reference (the gyro's own lag, a reference's
latency) to first order; bias and its drift are fitted per log; several logs of one rig share the
scale. A window's reference error is at most a row's worth of motion at each end, against the
whole window's change, so the regressor's noise is a fraction of a per cent of its spread and the
errors-in-variables bias negligible. Windows where the gyro clips, or whose reference did not
change, or that span a gap in the reference (longer than 3 windows) are left out.

The interval is the slope's sandwich covariance with the scores summed over contiguous blocks of
:data:`~tiltlog.sysid.intervals.BLOCK_S` (:func:`tiltlog.sysid.intervals.block_sandwich`: a walking
bias correlates neighbouring windows), ``+- t_{0.95, B-1} sd`` (the delta method through ``1 / a``), with :data:`SCALE_FLOOR` of the scale added in
quadrature (what the model of the increments leaves: the lag's and delay's first-order forms, a walking bias).
``model`` applies the scale (:attr:`GyroScale.correction`) only when 1 lies outside that interval.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy import signal, stats

from tiltlog.log import Log
from tiltlog.sysid.intervals import BLOCK_S, LEVEL, block_sandwich

__all__ = ["GyroScale", "estimate_gyro_scale", "window_s", "five_point_rate", "SCALE_FLOOR"]

_SMOOTH_HZ = 10.0
_EDGE_S = 0.5
_MIN_RATE_STD_DPS = 1.0
_MIN_SECONDS = 5.0
_MIN_WINDOWS = 12
_WINDOW_LIMITS_S = (0.08, 2.0)
#: The increments' model error, relative, added in quadrature to the interval: the lag's and delay's first-order
#: forms and the bias's walk leave ~0.1 % (set on 50 seeded stepped mocap references, checked on other seeds in
#: tests/test_diagnosis.py).
SCALE_FLOOR = 0.002


@dataclass(frozen=True)
class GyroScale:
    """The gyro's scale against the encoder.

    Attributes
    ----------
    scale : float
        The gyro reads ``scale`` times the encoder's rate (1 for a right scale factor; negative
        for a flipped sign).
    interval : tuple of float
        Its 90 % interval.
    n_blocks : int
        Contiguous blocks the interval was estimated over.
    window_s : float
        Length of the increments' windows (NaN when unknown).
    """

    scale: float
    interval: tuple[float, float] = (math.nan, math.nan)
    n_blocks: int = 0
    window_s: float = math.nan

    @property
    def significant(self) -> bool:
        """True when 1 lies outside the interval (the scale is known to be off)."""
        lo, hi = self.interval
        return bool(math.isfinite(lo) and math.isfinite(hi) and not lo <= 1.0 <= hi)

    def excludes(self, low: float, high: float) -> bool:
        """True when the interval lies wholly outside ``[low, high]`` (off by more than a margin)."""
        lo, hi = self.interval
        return bool(math.isfinite(lo) and math.isfinite(hi) and (hi < low or lo > high))

    @property
    def correction(self) -> float:
        """The scale ``model`` divides the gyro by: ``scale`` when :attr:`significant`, else 1."""
        return float(self.scale) if self.significant else 1.0


def five_point_rate(angle_deg: np.ndarray, rate_hz: float) -> np.ndarray:
    """Rate of an angle by the five-point stencil (zero phase, error ~(pi f / rate)^4 / 30), deg/s."""
    x = np.asarray(angle_deg, dtype=float)
    r = np.gradient(x) * rate_hz
    if x.size >= 5:
        r[2:-2] = (-x[4:] + 8 * x[3:-1] - 8 * x[1:-3] + x[:-4]) * (rate_hz / 12.0)
    return r


def window_s(gyro_dps: np.ndarray, angle_deg: np.ndarray, rate_hz: float) -> float:
    """A quarter of the motion's characteristic period ``2 pi std(angle) / std(rate)``, within 0.08-2 s.

    Over a quarter period an increment is about as large as the swing: the reference's error at
    the window's ends is small against it, and the gyro's bias has little time to add up.
    """
    a = np.asarray(angle_deg, dtype=float)
    a = signal.detrend(a) if a.size > 2 else a
    sa, sg = float(np.std(a)), float(np.std(np.asarray(gyro_dps, dtype=float) - np.mean(gyro_dps)))
    if not (sa > 0 and sg > 0):
        return _WINDOW_LIMITS_S[1]
    period = 2 * math.pi * sa / sg
    return float(np.clip(period / 4, *_WINDOW_LIMITS_S))


@dataclass(frozen=True)
class _Windows:
    G: np.ndarray          # the gyro's running integral on the log's grid, deg
    gs: np.ndarray         # the smoothed gyro on the log's grid, deg/s
    ta: np.ndarray         # window starts, s
    tb: np.ndarray         # window ends, s
    fs: float
    x: np.ndarray          # reference change over it, deg
    q: np.ndarray          # smoothed gyro change over it, deg/s
    d: np.ndarray          # window length, s
    tm: np.ndarray         # window middle, relative to the log's middle, in log lengths
    block: np.ndarray      # contiguous block of BLOCK_S, int
    w_s: float


def _windows(log: Log, bad: np.ndarray) -> _Windows | None:
    fs = float(log.sample_rate_hz)
    n = log.n_samples
    g = np.asarray(log.gyro_dps, dtype=float)
    enc = np.asarray(log.encoder_deg, dtype=float)
    ok = ~bad
    if n < 10 or np.count_nonzero(ok) < _MIN_SECONDS * fs:
        return None
    sos = signal.butter(2, min(_SMOOTH_HZ, 0.4 * fs), fs=fs, output="sos")
    gs = signal.sosfiltfilt(sos, g) if n > 15 else g
    if np.std(gs[ok]) < _MIN_RATE_STD_DPS:
        return None
    w = window_s(gs[ok], enc[ok], fs)
    w = max(w, 3.0 / fs)
    fresh = np.ones(n, dtype=bool)
    fresh[1:] = enc[1:] != enc[:-1]
    e = int(round(_EDGE_S * fs))
    fresh[:e] = False
    fresh[max(n - e, 0):] = False
    knots = np.flatnonzero(fresh)
    if knots.size < 3:
        return None
    t = np.arange(n) / fs
    grid = np.arange(t[knots[0]], t[knots[-1]], w)
    pick = np.unique(knots[np.clip(np.searchsorted(t[knots], grid), 0, knots.size - 1)])
    a, b = pick[:-1], pick[1:]
    dt = 1.0 / fs
    G = np.concatenate([[0.0], np.cumsum((g[1:] + g[:-1]) * (0.5 * dt))])
    B = np.concatenate([[0], np.cumsum(bad.astype(np.int64))])
    d = (b - a) * dt
    keep = (B[b + 1] - B[a] == 0) & (enc[b] != enc[a]) & (d <= 3 * w)
    a, b, d = a[keep], b[keep], d[keep]
    if a.size < _MIN_WINDOWS:
        return None
    mid = 0.5 * (t[a] + t[b])
    span = max(float(t[-1]), dt)
    return _Windows(G=G, gs=gs, ta=a / fs, tb=b / fs, fs=fs, x=enc[b] - enc[a], q=gs[b] - gs[a], d=d, tm=(mid - 0.5 * span) / span,
                    block=np.floor(mid / BLOCK_S).astype(np.int64), w_s=float(w))


def _integral(p: _Windows, shift_s: float, lag_s: float) -> np.ndarray:
    """The rate integrated over each window (the gyro's lag undone), the windows moved ``shift_s`` earlier."""
    grid = np.arange(p.G.size) / p.fs
    G = p.G + lag_s * p.gs if lag_s > 0 else p.G
    return np.interp(p.tb - shift_s, grid, G) - np.interp(p.ta - shift_s, grid, G)


def _bad_samples(log: Log) -> np.ndarray:
    from tiltlog.sysid.signals import detect_saturation

    sat, _ = detect_saturation(log.gyro_dps, log.gyro_saturation_dps, log.sample_rate_hz)
    sat = np.asarray(sat, dtype=bool)
    if sat.any():  # the smoothed gyro's reach, and a sample either side
        reach = int(round(0.1 * log.sample_rate_hz)) + 1
        sat = np.convolve(sat.astype(float), np.ones(2 * reach + 1), mode="same") > 0
    return sat


def estimate_gyro_scale(logs: Log | Sequence[Log], lag_s: float = 0.0) -> GyroScale | None:
    """The gyro's scale against the encoder over one or several logs of a rig.

    Parameters
    ----------
    logs : Log or sequence of Log
        The log(s), each with an encoder (on the log's uniform grid, as read).
    lag_s : float
        The gyro's identified first-order lag (0 or NaN: none): undone exactly on the increments,
        ``int rate dt = int gyro dt + lag_s * (gyro(b) - gyro(a))``, so that the scale compares like
        with like (the delay term alone would leave the lag's attenuation, -0.1 % at 1.5 Hz and 5 ms).

    Returns
    -------
    GyroScale or None
        None without an encoder or without enough unclipped motion (5 s, 1 deg/s spread, 12 windows).
    """
    lag = float(lag_s) if lag_s is not None and math.isfinite(lag_s) and lag_s > 0 else 0.0
    seq = [logs] if isinstance(logs, Log) else list(logs)
    parts = []
    for lg in seq:
        if lg.encoder_deg is None:
            return None
        one = _windows(lg, _bad_samples(lg))
        if one is not None:
            parts.append(one)
    if not parts:
        return None
    k = len(parts)
    rows = sum(p.x.size for p in parts)
    Z = np.zeros((rows, 1 + 3 * k))   # the gyro's increment, then per log: its rate change, bias, drift
    x = np.concatenate([p.x for p in parts])
    block = np.empty(rows, dtype=np.int64)
    r0, b0 = 0, 0
    for j, p in enumerate(parts):
        sl = slice(r0, r0 + p.x.size)
        Z[sl, 1 + 3 * j] = p.q
        Z[sl, 2 + 3 * j] = p.d
        Z[sl, 3 + 3 * j] = p.d * p.tm
        block[sl] = p.block - p.block.min() + b0
        b0 = int(block[sl].max()) + 1
        r0 += p.x.size
    # The reference's change on the left (its errors are the regression's residuals, unbiased), the
    # gyro's clean integral on the right: x = y / scale - (c / scale) q - (bias + drift t) d / scale.
    # The relative delay c: its first-order term fitted, then the gyro's integral taken over the
    # windows shifted by it, three times (what the first-order term leaves is its phase's cosine).
    shift = [0.0] * k
    for _ in range(3):
        r0 = 0
        for j, p in enumerate(parts):
            Z[r0:r0 + p.x.size, 0] = _integral(p, shift[j], lag)
            r0 += p.x.size
        norms = np.sqrt((Z * Z).sum(axis=0))  # columns of one norm: bias and drift do not make it ill-posed
        norms[norms == 0] = 1.0
        Zn = Z / norms
        beta, *_ = np.linalg.lstsq(Zn, x, rcond=None)
        a = beta[0] / norms[0]
        if not (math.isfinite(a) and a != 0):
            return None
        for j in range(k):
            shift[j] = float(np.clip(shift[j] - beta[1 + 3 * j] / norms[1 + 3 * j] / a, -0.5, 0.5))
    resid = x - Zn @ beta
    cov, nb = block_sandwich(Zn, resid, block)
    sd_a = math.sqrt(max(float(cov[0, 0]), 0.0)) / norms[0]
    scale = float(1.0 / a)
    t = stats.t.ppf(0.5 + LEVEL / 2, max(nb - 1, 1))
    # the delta method, sd(1/a) = sd(a) / a^2; the model's own error (SCALE_FLOOR) added in quadrature
    half = math.hypot(float(t * sd_a / a ** 2), SCALE_FLOOR * abs(scale))
    return GyroScale(scale, (scale - half, scale + half), int(nb), window_s=float(np.median([p.w_s for p in parts])))
