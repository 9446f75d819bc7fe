"""Noise figures for tuning: Allan deviation of the gyro, the tilt sensor's measurement variance.

The gyro's Allan deviation sigma(tau) is computed from the *angle error* ``e = integral(gyro) - encoder``
(or ``integral(gyro)`` over rest segments, where the true angle is constant): the average rate
error over tau is ``(e(t + tau) - e(t)) / tau``, so the overlapping Allan variance is

    sigma^2(tau) = < (e(t + 2 tau) - 2 e(t + tau) + e(t))^2 > / (2 tau^2)

and the motion cancels. It is fitted (non-negative least squares on sigma^2) with the standard terms

    sigma^2(tau) = 3 Q^2 / tau^2  +  N^2 / tau  +  K^2 tau / 3

(Q: angle quantisation / white angle noise such as the encoder's counts, N: angle random walk in
deg/s/sqrt(Hz), K: rate random walk in deg/s/sqrt(s)); N and K give the Kalman filters'
process noises per sample ``q_angle = N^2 Ts`` and ``q_bias = K^2 Ts`` (IEEE Std 952).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from tiltlog.log import Log
from tiltlog.sysid.model import SensorModel

__all__ = ["AllanFit", "allan_deviation", "gyro_noise", "predicted_tilt", "tilt_noise_var", "rest_mask"]


@dataclass(frozen=True)
class AllanFit:
    """Allan deviation of the gyro and its noise terms.

    Attributes
    ----------
    tau_s, adev_dps : numpy.ndarray
        Cluster times and overlapping Allan deviation.
    arw_dps_rt_hz : float
        Angle random walk N, deg/s/sqrt(Hz) (= deg/sqrt(s)).
    rrw_dps_rt_s : float
        Rate random walk K, deg/s/sqrt(s).
    quant_deg : float
        White angle-noise term Q, deg.
    source : str
        ``"rest"`` (gyro at rest), ``"encoder"`` (integrated gyro minus encoder) or ``"none"``.
    duration_s : float
        Data the figure is based on.
    """

    tau_s: np.ndarray
    adev_dps: np.ndarray
    arw_dps_rt_hz: float
    rrw_dps_rt_s: float
    quant_deg: float
    source: str
    duration_s: float

    def q_angle_deg2(self, dt_s: float) -> float:
        """Discrete angle process-noise variance per sample of ``dt_s``."""
        return float(self.arw_dps_rt_hz**2 * dt_s)

    def q_bias_dps2(self, dt_s: float) -> float:
        """Discrete bias process-noise variance per sample of ``dt_s``."""
        return float(self.rrw_dps_rt_s**2 * dt_s)


def rest_mask(log: Log, block_s: float = 1.0) -> np.ndarray:
    """Samples where the rig is at rest: 1 s blocks whose reference (encoder, else tilt) is still.

    A block rests when the encoder moves <= 0.1 deg (tilt <= 0.5 deg without an encoder) and the
    gyro's spread is near the quietest blocks'; both neighbours must rest too (no motion leaking in).
    """
    fs = log.sample_rate_hz
    nb = max(2, int(round(block_s * fs)))
    m = log.n_samples // nb
    out = np.zeros(log.n_samples, dtype=bool)
    if m < 3:
        return out
    g = log.gyro_dps[: m * nb].reshape(m, nb)
    g_std = g.std(axis=1)
    floor = float(np.percentile(g_std, 10))
    rest = g_std <= max(3.0 * floor, 0.05)
    if log.encoder_deg is not None:
        rest &= np.ptp(log.encoder_deg[: m * nb].reshape(m, nb), axis=1) <= 0.1
    else:
        rest &= np.ptp(log.tilt_deg[: m * nb].reshape(m, nb), axis=1) <= 0.5
    inner = rest.copy()
    inner[1:] &= rest[:-1]
    inner[:-1] &= rest[1:]
    out[: m * nb] = np.repeat(inner, nb)
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _avar_sums(e: np.ndarray, m: int) -> tuple[float, int]:
    if e.size < 2 * m + 1:
        return 0.0, 0
    d = e[2 * m :] - 2 * e[m:-m] + e[: -2 * m]
    return float(np.dot(d, d)), int(d.size)


def allan_deviation(segments: list[np.ndarray], dt_s: float, n_tau: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """Overlapping Allan deviation from angle-error segments (deg), pooled over segments.

    Returns ``(tau_s, adev_dps)`` for log-spaced cluster sizes that fit at least 4 times in the
    longest segment.
    """
    longest = max((s.size for s in segments), default=0)
    if longest < 16:
        return np.array([]), np.array([])
    ms = np.unique(np.round(np.logspace(0, math.log10(max(1, longest // 4)), n_tau)).astype(int))
    taus, adevs = [], []
    for m in ms:
        tot, cnt = 0.0, 0
        for s in segments:
            a, c = _avar_sums(s, int(m))
            tot, cnt = tot + a, cnt + c
        if cnt >= 8:
            tau = m * dt_s
            taus.append(tau)
            adevs.append(math.sqrt(tot / cnt / (2 * tau * tau)))
    return np.asarray(taus), np.asarray(adevs)


def _fit_terms(tau: np.ndarray, adev: np.ndarray, quantisation: bool = True,
               duration_s: float | None = None) -> tuple[float, float, float]:
    """Non-negative fit of ``(Q, N, K)``; ``quantisation=False`` leaves the Q term out (Q = 0).

    At rest there is no white angle noise to fit, and a free Q term would trade off against N at
    the few short cluster times where the two differ.
    """
    if tau.size < 3:
        return math.nan, math.nan, math.nan
    # Relative least squares on sigma^2, non-negative terms; each point weighted by the square root
    # of the number of independent clusters it rests on (its relative accuracy).
    cols = [1.0 / tau, tau / 3.0]
    if quantisation:
        cols.insert(0, 3.0 / tau**2)
    T = float(duration_s) if duration_s else float(tau[-1] * 4)
    w = np.sqrt(np.maximum(T / tau - 1.0, 1.0))
    A = np.column_stack(cols) / (adev**2)[:, None] * w[:, None]
    coef, _ = optimize.nnls(A, w)
    q2, n2, k2 = coef if quantisation else (0.0, *coef)
    return math.sqrt(q2), math.sqrt(n2), math.sqrt(k2)


def gyro_noise(log: Log, min_rest_s: float = 20.0) -> AllanFit:
    """Allan deviation and noise terms of the gyro: over rest segments, else against the encoder."""
    dt = log.dt_s
    rest = rest_mask(log)
    segs = [(a, b) for a, b in _runs(rest) if (b - a) * dt >= 4.0]
    total_rest = sum(b - a for a, b in segs) * dt
    if total_rest >= min_rest_s:
        pieces = [np.cumsum(log.gyro_dps[a:b] - log.gyro_dps[a:b].mean()) * dt for a, b in segs]
        source, dur = "rest", total_rest
    elif log.encoder_deg is not None:
        e = np.cumsum(log.gyro_dps) * dt - log.encoder_deg
        pieces, source, dur = [e], "encoder", log.duration_s
    else:
        return AllanFit(np.array([]), np.array([]), math.nan, math.nan, math.nan, "none", 0.0)
    tau, adev = allan_deviation(pieces, dt)
    # The encoder's counts are white angle noise in e = integral(gyro) - encoder; at rest there is none.
    q, n, k = _fit_terms(tau, adev, quantisation=source == "encoder", duration_s=dur)
    return AllanFit(tau, adev, n, k, q, source, dur)


def predicted_tilt(reference_deg: np.ndarray, sensor: SensorModel, sample_rate_hz: float) -> np.ndarray:
    """What a noise-free tilt sensor with model ``sensor`` would output for ``reference_deg``.

    The lag and pure delay as :meth:`SensorModel.apply` runs them, plus the acceleration term
    ``accel_s2 * theta''`` (second difference of the reference) passed through them.
    """
    y = sensor.apply(reference_deg, sample_rate_hz)
    if sensor.accel_s2 > 0:
        acc = np.gradient(np.gradient(np.asarray(reference_deg, dtype=float))) * sample_rate_hz**2
        y = y + sensor.accel_s2 * sensor.apply(acc, sample_rate_hz)
    return y


def tilt_noise_var(log: Log, sensor: SensorModel | None) -> tuple[float, str]:
    """Variance (deg^2) of the tilt sensor's error as the filters see it, and how it was found.

    From rest segments (spread of the fresh tilt samples around each segment's mean) when the log
    has 20 s of rest; else, with an encoder and a sensor model, from the residual of the fresh
    tilt samples against the model's prediction from the encoder (which includes the corruption by
    dynamic acceleration, an error the filters must also tolerate); else NaN.
    """
    rest = rest_mask(log)
    segs = [(a, b) for a, b in _runs(rest) if (b - a) * log.dt_s >= 4.0]
    if sum(b - a for a, b in segs) * log.dt_s >= 20.0:
        res = []
        for a, b in segs:
            v = log.tilt_deg[a:b][log.tilt_new[a:b]]
            if v.size > 2:
                res.append(v - v.mean())
        r = np.concatenate(res) if res else np.array([])
        if r.size > 10:
            # Quantisation (0.1 deg) alone gives step^2/12; never report less than that.
            return float(max(r.var(), 0.1**2 / 12)), "rest"
    if log.encoder_deg is not None and sensor is not None:
        pred = predicted_tilt(log.encoder_deg, sensor, log.sample_rate_hz)
        start = int(min(log.n_samples // 4, 2 * log.sample_rate_hz + 3 * sensor.group_delay_s * log.sample_rate_hz))
        r = (log.tilt_deg - pred)[start:][log.tilt_new[start:]]
        if r.size > 10:
            r = r - np.median(r)
            return float(max(np.mean(r * r), 0.1**2 / 12)), "encoder"
    return math.nan, "none"
