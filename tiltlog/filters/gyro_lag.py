"""Input corrections before a filter runs: the gyro's own lag, and the tilt's dynamic acceleration.

An analog MEMS gyro's output low-pass (MLX90609: 16 Hz, time constant ~10 ms) makes the
integrated gyro lag the true angle by ``tau_g * rate``: 0.6 deg at 60 deg/s, more than the rest
of a good filter's error. Inverting the first-order lag, ``omega = omega_g + tau_g d(omega_g)/dt``,
with a backward difference keeps it causal; integrated, the extra term telescopes to
``tau_g * (omega_g[k] - omega_g[0])``, so the gyro noise it amplifies barely reaches the angle.
"""

from __future__ import annotations

import numpy as np

__all__ = ["compensate_gyro_lag", "remove_dynamic_acceleration"]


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


def remove_dynamic_acceleration(tilt_deg: np.ndarray, gyro_dps: np.ndarray, dt_s: float, sensor) -> np.ndarray:
    """Take the tangential-acceleration term out of an accelerometer tilt, causally, with the gyro.

    The sensor reads ``lag * delay * (theta + accel_s2 theta'')`` (:class:`~tiltlog.sysid.model.SensorModel`);
    ``theta''`` is the gyro's backward difference, run through the same lag and delay
    (:meth:`SensorModel.apply`) and subtracted. Returns ``tilt_deg`` itself when ``accel_s2`` is 0.
    """
    if sensor is None or sensor.accel_s2 <= 0:
        return tilt_deg
    g = np.asarray(gyro_dps, dtype=float)
    acc = np.zeros_like(g)
    acc[1:] = np.diff(g) / dt_s
    return np.asarray(tilt_deg, dtype=float) - sensor.accel_s2 * sensor.apply(acc, 1.0 / dt_s)
