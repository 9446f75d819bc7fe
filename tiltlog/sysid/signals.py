"""Signal preparation shared by the sysid steps: decimation, rates, saturation masks, hold rate.

Everything spectral in :mod:`tiltlog.sysid` works on a decimated copy of the log
(:class:`Prepared`, ~100 Hz): the tilt sensor's band is a few hertz, and applying the
*same* linear-phase anti-alias filter (:func:`scipy.signal.resample_poly`) to every
channel leaves every ratio of spectra (H1 = Pxy / Pxx) and every cross-correlation lag
unchanged, so the decimation is lossless for the band and 10x cheaper for a 1 kHz log.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from scipy import signal

from tiltlog.log import Log

__all__ = [
    "TARGET_RATE_HZ",
    "Prepared",
    "prepare",
    "central_rate",
    "central_rate_gain",
    "detect_saturation",
    "good_runs",
]

#: Rate the spectral work runs at (the decimation factor is the integer nearest below rate / this).
TARGET_RATE_HZ = 100.0
_THREADED_SAMPLES = 1_000_000  # decimate in threads from this many samples (all channels) on


@dataclass(frozen=True, eq=False)
class Prepared:
    """A log decimated for spectral work.

    Attributes
    ----------
    rate_hz : float
        Decimated rate (``log.sample_rate_hz / factor``).
    factor : int
        Decimation factor.
    tilt_deg, gyro_dps : numpy.ndarray
        Decimated channels, shape (m,).
    encoder_deg : numpy.ndarray or None
        Decimated encoder, shape (m,), or None.
    gyro_bad : numpy.ndarray
        Boolean, shape (m,): decimated gyro samples touched by saturation (dilated by the
        anti-alias filter's reach).
    saturation_fraction : float
        Fraction of the log's gyro samples at the clipping level.
    saturation_dps : float or None
        The clipping level, when found.
    tilt_update_hz : float
        Rate at which the tilt value really changes (from ``log.tilt_new``).
    """

    rate_hz: float
    factor: int
    tilt_deg: np.ndarray
    gyro_dps: np.ndarray
    encoder_deg: np.ndarray | None
    gyro_bad: np.ndarray
    saturation_fraction: float
    saturation_dps: float | None
    tilt_update_hz: float

    @property
    def n_samples(self) -> int:
        return int(self.tilt_deg.shape[0])


def detect_saturation(
    gyro_dps: np.ndarray, known_dps: float | None = None, rate_hz: float | None = None
) -> tuple[np.ndarray, float | None]:
    """Samples at the gyro's clipping level.

    The level is ``known_dps`` when given (``Log.gyro_saturation_dps``, found when the log was
    aligned), else the one :func:`tiltlog.io.align.gyro_saturation` finds -- one detector for the
    whole tool, so ``info`` and ``identify`` never disagree about clipping.

    Parameters
    ----------
    gyro_dps : numpy.ndarray
        Gyro rate, shape (n,).
    known_dps : float or None
        A clipping level already known.
    rate_hz : float or None
        The gyro's rate (lets the detector tell a clipped plateau from a slow quantised peak).

    Returns
    -------
    (mask, level_dps)
        Boolean mask, shape (n,), and the clipping level (None when none was found).
    """
    from tiltlog.io.align import gyro_saturation

    g = np.asarray(gyro_dps, dtype=float)
    if g.size == 0:
        return np.zeros(g.shape, dtype=bool), None
    level = known_dps if known_dps is not None and np.isfinite(known_dps) and known_dps > 0 else None
    if level is None:
        level = gyro_saturation(g, rate_hz=rate_hz)[1]
    if level is None:
        return np.zeros(g.shape, dtype=bool), None
    return np.abs(g) >= level * (1 - 1e-9), float(level)


def _touched(mask: np.ndarray, reach: int, q: int, m: int) -> np.ndarray:
    """``mask`` dilated by ``reach`` samples each way, at every ``q``-th sample (the first ``m``).

    The same as ``binary_dilation(mask, ones(2 * reach + 1))[::q][:m]``, by counts of a cumulative sum
    evaluated only where it is kept (a 1 kHz hour: 10 ms, not 0.6 s).
    """
    n = mask.size
    count = np.concatenate([[0], np.cumsum(mask, dtype=np.int64)])  # count[j] = mask[:j].sum()
    pos = np.arange(m, dtype=np.int64) * q
    return count[np.minimum(pos + reach + 1, n)] > count[np.maximum(pos - reach, 0)]


def _decimate(x: np.ndarray, q: int) -> np.ndarray:
    return signal.resample_poly(x, 1, q, padtype="line") if q > 1 else np.asarray(x, dtype=float).copy()


def _decimate_all(channels: list[np.ndarray | None], q: int) -> list[np.ndarray | None]:
    """Each channel (None stays None) decimated by ``q``.

    A long log's channels are filtered in threads: the filter runs without the GIL, so they share
    the cores (a 1 kHz hour: 0.24 s -> 0.13 s on two) and the results are the same.
    """
    todo = [c for c in channels if c is not None]
    if q == 1 or sum(c.size for c in todo) < _THREADED_SAMPLES or len(todo) < 2:
        done = [_decimate(c, q) for c in todo]
    else:
        with ThreadPoolExecutor(max_workers=len(todo)) as pool:  # joined on exit: no thread outlives the call
            done = list(pool.map(lambda c: _decimate(c, q), todo))
    it = iter(done)
    return [None if c is None else next(it) for c in channels]


def prepare(log: Log, target_hz: float = TARGET_RATE_HZ) -> Prepared:
    """Decimate a log for spectral work and find where its gyro saturates.

    Parameters
    ----------
    log : Log
        The log.
    target_hz : float
        Rate to decimate to (an integer factor is used, so the result is >= ``target_hz``).

    Returns
    -------
    Prepared
    """
    q = max(1, int(log.sample_rate_hz // target_hz))
    sat, level = detect_saturation(log.gyro_dps, log.gyro_saturation_dps, log.sample_rate_hz)
    m = -(-log.n_samples // q)
    if sat.any():
        reach = 10 * q + 1  # resample_poly's default half-length is 10 * q taps
        bad = _touched(sat, reach, q, m)
    else:
        bad = np.zeros(m, dtype=bool)
    n_new = int(np.count_nonzero(log.tilt_new))
    tilt, gyro, encoder = _decimate_all([log.tilt_deg, log.gyro_dps, log.encoder_deg], q)
    return Prepared(
        rate_hz=log.sample_rate_hz / q,
        factor=q,
        tilt_deg=tilt,
        gyro_dps=gyro,
        encoder_deg=encoder,
        gyro_bad=bad,
        saturation_fraction=max(float(sat.mean()) if sat.size else 0.0, float(log.gyro_saturation_fraction)),
        saturation_dps=level,
        tilt_update_hz=min(log.sample_rate_hz, n_new / max(log.duration_s, 1e-12)),
    )


def central_rate(angle_deg: np.ndarray, rate_hz: float) -> np.ndarray:
    """Rate of an angle by the central difference (zero phase), in deg/s, shape (n,)."""
    return np.gradient(np.asarray(angle_deg, dtype=float)) * rate_hz


def central_rate_gain(f_hz: np.ndarray, rate_hz: float) -> np.ndarray:
    """Gain of :func:`central_rate` relative to the exact derivative: ``sinc(2 f / rate)`` (real)."""
    return np.sinc(2.0 * np.asarray(f_hz, dtype=float) / rate_hz)


def good_runs(bad: np.ndarray, min_len: int) -> list[tuple[int, int]]:
    """Contiguous ``[start, stop)`` runs of ``~bad`` at least ``min_len`` long."""
    good = ~np.asarray(bad, dtype=bool)
    if good.size == 0:
        return []
    edges = np.diff(np.concatenate([[0], good.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [(int(a), int(b)) for a, b in zip(starts, stops) if b - a >= min_len]
