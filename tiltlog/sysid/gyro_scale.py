"""The gyro's scale against the encoder: ``gyro = scale * d(encoder)/dt + bias``, with a 90 % interval.

A real MPU6050 rig read 0.89-0.92 of the encoder's rate: an integrated gyro then loses a tenth
of every swing, which the sensor model has no place for. The scale is the slope of the gyro
against the encoder's rate (a five-point derivative: a central difference reads a 5 Hz motion
1.6 % slow at 100 Hz, which on a fast run biases the slope by tenths of a per cent), both smoothed by the same zero-phase low-pass
(the encoder's counts make its rate noisy), the encoder rate passed through the gyro's own
identified lag first, over the samples where the gyro is not clipped. Several logs of one rig
share the slope; each has its own bias.

The interval is the slope's sandwich covariance with the scores summed over contiguous blocks
(:func:`tiltlog.sysid.intervals.block_sandwich`; the residuals are low-passed and correlated),
``+- t_{0.95, B-1} sd``, at least :data:`SCALE_FLOOR` of it. ``model`` applies the scale (:attr:`GyroScale.correction`) only when 1
lies outside that interval.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal, stats

from tiltlog.sysid.intervals import BLOCK_S, LEVEL, block_sandwich
from tiltlog.sysid.signals import Prepared

__all__ = ["GyroScale", "estimate_gyro_scale"]

_SMOOTH_HZ = 10.0
_EDGE_S = 1.0
_MIN_RATE_STD_DPS = 1.0
_MIN_SECONDS = 5.0
#: Smallest half-width of the interval: the rate's smoothing, the lag's model and the bias's walk
#: leave ~0.1 % (set on the first 12 cases of the coverage study, checked on the others).
SCALE_FLOOR = 0.002


@dataclass(frozen=True)
class GyroScale:
    """The gyro's scale against the encoder.

    Attributes
    ----------
    scale : float
        The gyro reads ``scale`` times the encoder's rate (1 for a right scale factor).
    interval : tuple of float
        Its 90 % interval.
    n_blocks : int
        Contiguous blocks the interval was estimated over.
    """

    scale: float
    interval: tuple[float, float] = (math.nan, math.nan)
    n_blocks: int = 0

    @property
    def significant(self) -> bool:
        """True when 1 lies outside the interval (the scale is known to be off)."""
        lo, hi = self.interval
        return bool(math.isfinite(lo) and math.isfinite(hi) and not lo <= 1.0 <= hi)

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


def _one(prep: Prepared, lag_s: float):
    fs = prep.rate_hz
    sos = signal.butter(2, min(_SMOOTH_HZ, 0.4 * fs), fs=fs, output="sos")
    g = signal.sosfiltfilt(sos, prep.gyro_dps)
    r = signal.sosfiltfilt(sos, five_point_rate(prep.encoder_deg, fs))
    if lag_s > 0:  # the gyro's own low-pass, so that the slope compares like with like
        b, a = signal.bilinear([1.0], [lag_s, 1.0], fs=fs)
        r = signal.lfilter(b, a, r, zi=signal.lfilter_zi(b, a) * r[0])[0]
    ok = ~np.asarray(prep.gyro_bad, dtype=bool)
    e = int(round(_EDGE_S * fs))
    ok[:e] = False
    ok[max(ok.size - e, 0):] = False
    if np.count_nonzero(ok) < _MIN_SECONDS * fs or np.std(r[ok]) < _MIN_RATE_STD_DPS:
        return None
    idx = np.flatnonzero(ok)
    nb = max(2, int(idx.size / fs / BLOCK_S))
    block = (np.arange(idx.size) * nb) // idx.size
    rc = r[idx] - r[idx].mean()
    gc = g[idx] - g[idx].mean()
    return rc, gc, block


def estimate_gyro_scale(preps, lag_s: float = 0.0) -> GyroScale | None:
    """The gyro's scale against the encoder over one or several decimated logs of a rig.

    Parameters
    ----------
    preps : Prepared or list of Prepared
        The decimated log(s) (:func:`tiltlog.sysid.signals.prepare`), each with an encoder.
    lag_s : float
        The gyro's identified first-order lag (0 or NaN: none).

    Returns
    -------
    GyroScale or None
        None without an encoder or without enough unclipped motion.
    """
    preps = list(preps) if isinstance(preps, (list, tuple)) else [preps]
    lag = lag_s if math.isfinite(lag_s) and lag_s > 0 else 0.0
    parts = []
    for p in preps:
        if p.encoder_deg is None:
            return None
        one = _one(p, lag)
        if one is not None:
            parts.append(one)
    if not parts:
        return None
    x = np.concatenate([a for a, _, _ in parts])
    y = np.concatenate([b for _, b, _ in parts])
    offsets = np.cumsum([0] + [int(c.max()) + 1 for _, _, c in parts])
    block = np.concatenate([c + o for (_, _, c), o in zip(parts, offsets)])
    scale = float(x @ y / (x @ x))           # per-log means removed: one slope, a bias per log
    cov, nb = block_sandwich(x[:, None], y - scale * x, block)
    t = stats.t.ppf(0.5 + LEVEL / 2, max(nb - 1, 1))
    half = max(float(t * math.sqrt(max(cov[0, 0], 0.0))), SCALE_FLOOR * abs(scale))
    return GyroScale(scale, (scale - half, scale + half), int(nb))
