"""Compensation of the gyro's own lag before any filter integrates it.

An analog MEMS gyro's output low-pass (MLX90609: 16 Hz, time constant ~10 ms) makes the
integrated gyro lag the true angle by ``tau_g * rate``: 0.6 deg at 60 deg/s, more than the rest
of a good filter's error. Inverting the first-order lag, ``omega = omega_g + tau_g d(omega_g)/dt``,
with a backward difference keeps it causal; integrated, the extra term telescopes to
``tau_g * (omega_g[k] - omega_g[0])``, so the gyro noise it amplifies barely reaches the angle.
"""

from __future__ import annotations

import numpy as np

__all__ = ["compensate_gyro_lag"]


def compensate_gyro_lag(gyro_dps: np.ndarray, dt_s: float, lag_s: float) -> np.ndarray:
    """Undo a first-order gyro lag of ``lag_s`` seconds, causally.

    Parameters
    ----------
    gyro_dps : numpy.ndarray
        Gyro rate, deg/s, shape (n,).
    dt_s : float
        Sample period, s.
    lag_s : float
        The lag's time constant, s (0 returns the input unchanged).

    Returns
    -------
    numpy.ndarray
        ``g[k] + (lag_s / dt_s) * (g[k] - g[k-1])`` (the first sample unchanged), shape (n,).
    """
    g = np.asarray(gyro_dps, dtype=float)
    if lag_s == 0 or g.size < 2:
        return g
    out = g.copy()
    out[1:] += (lag_s / dt_s) * np.diff(g)
    return out
