"""Complementary filter, eq. 34-35 (Fig. 7): the paper's pre-filter.

``theta_f = s/(s+beta) theta_gyro + beta/(s+beta) theta_tilt``, with
``theta_gyro`` the gyro integral delayed by N samples so that both inputs are
synchronous (the output is therefore still delayed by N).  Written as
``theta_f = theta_gyro + LP(theta_tilt - theta_gyro)`` with ``LP = beta/(s+beta)``,
so the two branches sum to one exactly in discrete time too.

Discretisation: bilinear (Tustin) transform of ``beta/(s+beta)``,
``b = c/(1+c) [1, 1]``, ``a = [1, -(1-c)/(1+c)]`` with ``c = beta Ts / 2`` (DC gain
exactly 1, no added sample of delay; ``scipy.signal.bilinear`` gives the same
coefficients).  The low-pass starts in steady state on the first difference, so
the output starts at the first tilt sample.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

from tiltlog.errors import ParamsError
from tiltlog.filters.base import as_signal_pair
from tiltlog.filters.simple import gyro_angle_increments

__all__ = ["complementary", "lowpass_coefficients"]


def lowpass_coefficients(beta_rad_s: float, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear-transform coefficients ``(b, a)`` of ``beta / (s + beta)`` at step ``dt_s``."""
    if not beta_rad_s > 0 or not dt_s > 0:
        raise ParamsError(f"beta_rad_s and dt_s must be > 0, got {beta_rad_s!r}, {dt_s!r}")
    c = 0.5 * beta_rad_s * dt_s
    b0 = c / (1.0 + c)
    return np.array([b0, b0]), np.array([1.0, -(1.0 - c) / (1.0 + c)])


def complementary(tilt_deg: np.ndarray, gyro_dps: np.ndarray, dt_s: float, beta_rad_s: float = 1.0,
                  delay_samples: int = 0) -> np.ndarray:
    """Complementary filter of tilt and the N-sample delayed gyro integral.

    Parameters
    ----------
    tilt_deg, gyro_dps : numpy.ndarray
        Tilt (deg) and gyro rate (deg/s), shape (n,).
    dt_s : float
        Sample period in seconds.
    beta_rad_s : float
        Crossover in rad/s (paper: 1).
    delay_samples : int
        N: the gyro integral is delayed by N samples to match the tilt sensor.

    Returns
    -------
    numpy.ndarray
        Fused angle in degrees, shape (n,), still delayed by about N samples.
    """
    tilt, gyro = as_signal_pair(tilt_deg, gyro_dps)
    N = int(delay_samples)
    if N < 0:
        raise ParamsError(f"delay_samples must be >= 0, got {delay_samples!r}")
    g = gyro_angle_increments(gyro, dt_s)
    if N:
        gd = np.zeros_like(g)
        gd[N:] = g[:-N] if N < g.size else gd[N:]
    else:
        gd = g
    diff = tilt - gd
    b, a = lowpass_coefficients(beta_rad_s, dt_s)
    zi = np.array([(1.0 - b[0]) * diff[0]])  # steady state of the DF-II-T state at unit DC gain
    low, _ = lfilter(b, a, diff, zi=zi)
    return gd + low
