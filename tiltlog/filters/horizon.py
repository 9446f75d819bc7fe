"""Delayed-horizon Kalman filter with an output predictor (PX4 EKF2's scheme).

The filter runs on the *delayed horizon* ``s = k - N``: the tilt sample that
arrives new at ``k`` measures ``theta_s`` and is fused there, with every new tilt
sample used once.  The output at ``k`` predicts the horizon estimate forward over
the N buffered gyro samples::

    theta_k = theta_s + Ts * sum_{i=s}^{k-1} (u_i - b_s),   b_k = b_s

This is the exact linear-Gaussian answer for a constant delay: it equals the
estimate of an augmented-state KF ``[theta_k, b_k, theta_{k-1}, ..., theta_{k-N}]``
(tested), at the cost of a 2-state filter.  Before the first N samples no tilt
sample of the log's time span has arrived and the output is the integrated gyro
from the first tilt sample.
"""

from __future__ import annotations

import numpy as np

from tiltlog.errors import ParamsError
from tiltlog.filters._engine import add_linear, angle_bias_block, fill_states, kalman_updates, prior_at
from tiltlog.filters.base import as_signal_pair
from tiltlog.filters.angle_bias import angle_bias_model, check_kalman_params, check_mask
from tiltlog.filters.simple import gyro_angle_increments

__all__ = ["delayed_horizon", "horizon_core"]


def horizon_core(theta_ol: np.ndarray, hx_ol: np.ndarray, y: np.ndarray, new: np.ndarray, N: int,
                 F: np.ndarray, Q: np.ndarray, H: np.ndarray, R: float, P0: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Delayed-horizon KF in error-state form around an open-loop prediction.

    Parameters
    ----------
    theta_ol : numpy.ndarray
        Open-loop angle (model run from the initial state, no measurement), shape (n,).
    hx_ol : numpy.ndarray
        ``H x_ol`` at every sample, shape (n,).
    y : numpy.ndarray
        Measurement arriving at each sample, shape (n,); used where ``new``.
    new : numpy.ndarray
        Boolean, shape (n,): a measurement arrives at ``k`` and measures the state at ``k - N``.
    N : int
        Horizon delay in samples.
    F, Q, H, R, P0
        Model: one-step transition (state[0] = angle, state[1] = bias, other states
        must not enter the angle row), process noise, measurement row, variance and
        the covariance of the initial state (at sample 0).

    Returns
    -------
    theta_deg, bias_dps : numpy.ndarray
        Estimates at every sample, shape (n,) each.
    """
    n = theta_ol.shape[0]
    if N < 0:
        raise ParamsError(f"delay_samples must be >= 0, got {N}")
    theta = theta_ol.copy()
    bias = np.zeros(n)
    if N >= n:
        return theta, bias
    m = n - N
    s_idx: np.ndarray | None            # the updates' samples (from N on); None: every sample
    gaps: np.ndarray | int
    if new.all():                       # constant spacing, known without a pass over the mask
        s_idx, gaps, first = None, 1, 0
        d = y[N:] - hx_ol[:m]
    else:
        s_idx = np.flatnonzero(new[N:])
        if s_idx.size == 0:
            return theta, bias
        d = y[s_idx + N] - hx_ol[s_idx]
        gaps, first = np.diff(s_idx), int(s_idx[0])
    P_first = prior_at(F, Q, P0, first)
    FN = np.linalg.matrix_power(F, N)
    dim = F.shape[0]
    f01 = angle_bias_block(F)
    if f01 is not None:
        # output rows: the predicted angle F^N[0] e (angle row of F^N only has angle and bias) and the bias
        C = np.zeros((2, dim))
        C[0], C[1, 1] = FN[0], 1.0
        alpha, beta = kalman_updates(d, F, Q, H, R, P_first, gaps, C)
        if s_idx is None:
            theta[N:] += alpha
            bias[N:] = beta
        else:
            add_linear(theta[N:], bias[N:], alpha, beta, s_idx, f01)
        return theta, bias
    C = np.eye(dim)[:2]
    if s_idx is None:
        s_idx = np.arange(m)
    e_post = np.zeros((s_idx.size, dim))
    e_post[:, :2] = kalman_updates(d, F, Q, H, R, P_first, gaps, C).T
    e_th, e_b = fill_states(e_post, s_idx, m, F)
    theta[N:] += FN[0, 0] * e_th + FN[0, 1] * e_b
    bias[N:] = e_b
    return theta, bias


def delayed_horizon(tilt_deg: np.ndarray, gyro_dps: np.ndarray, dt_s: float, A1_deg2: float,
                    q_angle_deg2: float, q_bias_dps2: float, delay_samples: int,
                    tilt_new: np.ndarray | None = None, p0_bias_dps2: float = 1.0
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Exact delayed-horizon KF for a pure tilt delay of ``delay_samples``.

    Parameters
    ----------
    tilt_deg, gyro_dps : numpy.ndarray
        Tilt (deg) and gyro (deg/s), shape (n,).
    dt_s : float
        Sample period, s.
    A1_deg2 : float
        Variance of each fused tilt sample, deg^2.
    q_angle_deg2, q_bias_dps2 : float
        Process-noise variances per sample, deg^2 and (deg/s)^2.
    delay_samples : int
        N: a tilt sample new at ``k`` measures the angle at ``k - N``.
    tilt_new : numpy.ndarray or None
        Boolean mask of new tilt samples, shape (n,); None = every sample.
    p0_bias_dps2 : float
        Initial bias variance, (deg/s)^2.

    Returns
    -------
    theta_deg, bias_dps : numpy.ndarray
        Angle (deg) and bias (deg/s, eq. 1 sign) at every sample, shape (n,) each.
    """
    tilt, gyro = as_signal_pair(tilt_deg, gyro_dps)
    check_kalman_params(A1_deg2, q_angle_deg2, q_bias_dps2)
    new = check_mask(tilt_new, tilt.size)
    F, Q, H = angle_bias_model(dt_s, q_angle_deg2, q_bias_dps2)
    theta_ol = tilt[0] + gyro_angle_increments(gyro, dt_s)
    P0 = np.diag([float(A1_deg2), float(p0_bias_dps2)])
    return horizon_core(theta_ol, theta_ol, tilt, new, int(delay_samples), F, Q, H, float(A1_deg2), P0)
