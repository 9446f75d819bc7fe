"""The two baselines: the raw tilt sensor and the integrated gyro."""

from __future__ import annotations

import numpy as np

from tiltlog.filters.base import as_signal_pair

__all__ = ["tilt_only", "gyro_integral", "gyro_angle_increments"]


def gyro_angle_increments(gyro_dps: np.ndarray, dt_s: float) -> np.ndarray:
    """Integrated gyro ``Ts * sum_{i<k} u_i`` in degrees, shape (n,), starting at 0.

    The gyro sample ``u_k`` drives the step ``k -> k+1`` (eq. 24), so the value at
    ``k`` uses gyro samples up to ``k - 1`` only.
    """
    out = np.empty(gyro_dps.shape[0])
    out[0] = 0.0
    np.cumsum(gyro_dps[:-1], out=out[1:])
    out[1:] *= dt_s
    return out


def tilt_only(tilt_deg: np.ndarray) -> np.ndarray:
    """The tilt sensor as it is ("before" in the paper's tables), degrees, shape (n,)."""
    return np.array(tilt_deg, dtype=float)


def gyro_integral(tilt_deg: np.ndarray, gyro_dps: np.ndarray, dt_s: float) -> np.ndarray:
    """The gyro integrated from the first tilt sample (drifts with the bias, Fig. 4).

    Parameters
    ----------
    tilt_deg, gyro_dps : numpy.ndarray
        Tilt (deg) and gyro rate (deg/s), shape (n,).
    dt_s : float
        Sample period in seconds.

    Returns
    -------
    numpy.ndarray
        ``tilt_deg[0] + Ts * sum_{i<k} gyro_dps[i]``, degrees, shape (n,).
    """
    tilt, gyro = as_signal_pair(tilt_deg, gyro_dps)
    return tilt[0] + gyro_angle_increments(gyro, dt_s)
