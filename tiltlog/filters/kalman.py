"""Standard Kalman filter (eq. 5-9) on the angle/bias model of eq. 24-25, ignoring the delay.

State ``x = [theta_deg, bias_dps]`` with the eq. 1 bias sign (see :mod:`tiltlog.filters.base`)::

    F = [[1, -Ts], [0, 1]],  G = [Ts, 0],  H = [1, 0],  Q = diag(q_angle, q_bias)

Initial state ``[tilt_0, 0]`` with covariance ``diag(A1, p0_bias)``.  Every *new*
tilt sample (``tilt_new``) is fused once, as a measurement of the current angle,
with variance ``A1``; a held repeat is not a measurement.
"""

from __future__ import annotations

import numpy as np

from tiltlog.filters.angle_bias import angle_bias_model, check_kalman_params, check_mask
from tiltlog.filters.horizon import delayed_horizon

# the model and checks live in angle_bias (kept importable from here for existing callers)
__all__ = ["kalman", "angle_bias_model", "check_mask", "check_kalman_params"]


def kalman(tilt_deg: np.ndarray, gyro_dps: np.ndarray, dt_s: float, A1_deg2: float, q_angle_deg2: float,
           q_bias_dps2: float, tilt_new: np.ndarray | None = None, p0_bias_dps2: float = 1.0
           ) -> tuple[np.ndarray, np.ndarray]:
    """Standard KF ignoring the delay; fuses every new tilt sample.

    Parameters
    ----------
    tilt_deg, gyro_dps : numpy.ndarray
        Tilt (deg) and gyro (deg/s), shape (n,).
    dt_s : float
        Sample period, s.
    A1_deg2 : float
        Tilt measurement variance, deg^2.
    q_angle_deg2, q_bias_dps2 : float
        Process-noise variances per sample, deg^2 and (deg/s)^2.
    tilt_new : numpy.ndarray or None
        Boolean mask of new tilt samples, shape (n,); None = every sample.
    p0_bias_dps2 : float
        Initial bias variance, (deg/s)^2.

    Returns
    -------
    theta_deg, bias_dps : numpy.ndarray
        Posterior angle and bias at every sample, shape (n,) each.
    """
    return delayed_horizon(tilt_deg, gyro_dps, dt_s, A1_deg2, q_angle_deg2, q_bias_dps2, 0,
                           tilt_new=tilt_new, p0_bias_dps2=p0_bias_dps2)
