"""The angle/bias model of eq. 24-25 and the argument checks every Kalman-type filter shares.

State ``x = [theta_deg, bias_dps]`` with the eq. 1 bias sign (see :mod:`tiltlog.filters.base`)::

    F = [[1, -Ts], [0, 1]],  G = [Ts, 0],  H = [1, 0],  Q = diag(q_angle, q_bias)

Kept apart from :mod:`tiltlog.filters.kalman` so that ``kalman`` (which runs the
delayed-horizon filter with ``N = 0``) and ``horizon`` both import it without
importing each other.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from tiltlog.errors import ParamsError

__all__ = ["angle_bias_model", "check_mask", "check_kalman_params"]


def angle_bias_model(dt_s: float, q_angle_deg2: float, q_bias_dps2: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(F, Q, H)`` of the eq. 24-25 model with the eq. 1 bias sign."""
    F = np.array([[1.0, -dt_s], [0.0, 1.0]])
    Q = np.diag([float(q_angle_deg2), float(q_bias_dps2)])
    H = np.array([1.0, 0.0])
    return F, Q, H


def check_mask(tilt_new: ArrayLike | None, n: int) -> np.ndarray:
    """``tilt_new`` as a boolean array of length n (all True when None)."""
    if tilt_new is None:
        return np.ones(n, dtype=bool)
    m = np.asarray(tilt_new, dtype=bool)
    if m.shape != (n,):
        raise ParamsError(f"tilt_new must have shape ({n},), got {m.shape}")
    return m


def check_kalman_params(A1_deg2: float, q_angle_deg2: float, q_bias_dps2: float) -> None:
    """Kalman methods need strictly positive variances (a steady-state gain must exist)."""
    for name, v in (("A1_deg2", A1_deg2), ("q_angle_deg2", q_angle_deg2), ("q_bias_dps2", q_bias_dps2)):
        if not (np.isfinite(v) and v > 0):
            raise ParamsError(f"{name} must be finite and > 0 for the Kalman filters, got {v!r}")
