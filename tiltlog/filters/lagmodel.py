"""``model``: a Kalman filter that knows the identified sensor lag as well as its delay.

The tilt sensor is ``y(t) = (h * theta)(t - delay_s)`` (:class:`tiltlog.sysid.model.SensorModel`).
With ``N = round(delay_s / Ts)`` the filter is a delayed-horizon KF (see
:mod:`tiltlog.filters.horizon`) whose horizon state carries the lag:

* ``first_order``  -- state ``[theta, b, z]``, ``dz/dt = (theta - z) / tau``, ``y = z``;
* ``second_order`` -- state ``[theta, b, z, dz/dt]``, ``z'' = w0^2 (theta - z) - 2 zeta w0 z'``, ``y = z``;

both discretised exactly (matrix exponential of the augmented continuous system
with the gyro held over each sample; the angle is then piecewise linear, so this
equals a first-order-hold discretisation of the lag alone).  The lag states start
at rest on the first tilt sample (fully correlated with the angle).

* ``moving_average`` -- the window reformulation: an output averaging the ``L``
  samples ``theta_{k-N-L+1} .. theta_{k-N}`` equals
  ``theta_s + (Ts/L) sum_{m=0}^{L-2} (L-1-m) u_{s+m} - b Ts (L-1)/2`` with ``s = k-N-L+1``,
  so the horizon filter at ``s`` fuses ``y - (Ts/L) sum(...)`` with ``H = [1, -Ts (L-1)/2]``.
  The gyro noise inside the window adds ``q_angle (L-1)(2L-1) / (6L)`` to the
  measurement variance; the correlation this noise (and the sensor's) creates
  between consecutive outputs is not modelled -- it is absorbed in ``A1``.
* ``none`` -- the plain delayed-horizon filter.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
from scipy.signal import lfilter, lfilter_zi

from tiltlog.errors import ParamsError
from tiltlog.filters.base import as_signal_pair
from tiltlog.filters.horizon import horizon_core
from tiltlog.filters.angle_bias import angle_bias_model, check_kalman_params, check_mask
from tiltlog.filters.simple import gyro_angle_increments
from tiltlog.sysid.model import SensorModel
from tiltlog.timebase import to_samples_dt

__all__ = ["model_kalman", "lag_state_model", "window_length", "delay_in_samples"]


def delay_in_samples(sensor: SensorModel, dt_s: float) -> int:
    """The sensor's pure delay rounded to whole samples."""
    if not (math.isfinite(sensor.delay_s) and sensor.delay_s >= 0):
        raise ParamsError(f"sensor delay_s must be finite and >= 0, got {sensor.delay_s!r}")
    return to_samples_dt(sensor.delay_s, dt_s)


def window_length(sensor: SensorModel, dt_s: float) -> int:
    """Moving-average window in samples, ``L = round(window_s / Ts)`` (at least 1)."""
    if not (math.isfinite(sensor.window_s) and sensor.window_s >= 0):
        raise ParamsError(f"moving_average needs a finite window_s >= 0, got {sensor.window_s!r}")
    return max(1, to_samples_dt(sensor.window_s, dt_s))


def lag_state_model(sensor: SensorModel, dt_s: float, q_angle_deg2: float,
                    q_bias_dps2: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Discrete augmented model ``(F, G, Q, H)`` for a first- or second-order lag.

    State ``[theta, b, z(, dz/dt)]``; ``theta_k = theta_{k-1} + Ts (u_{k-1} - b_{k-1})``.
    """
    if sensor.kind == "first_order":
        tau = float(sensor.tau_s)
        if not (math.isfinite(tau) and tau > 0):
            raise ParamsError(f"first_order sensor needs tau_s > 0, got {sensor.tau_s!r}")
        Ac = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 0.0], [1.0 / tau, 0.0, -1.0 / tau]])
    elif sensor.kind == "second_order":
        f0, zeta = float(sensor.f0_hz), float(sensor.zeta)
        if not (math.isfinite(f0) and f0 > 0 and math.isfinite(zeta) and zeta > 0):
            raise ParamsError(f"second_order sensor needs f0_hz > 0 and zeta > 0, got {f0!r}, {zeta!r}")
        w0 = 2 * math.pi * f0
        Ac = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0],
                       [w0 ** 2, 0.0, -w0 ** 2, -2 * zeta * w0]])
    else:
        raise ParamsError(f"lag_state_model needs a first_order or second_order sensor, got {sensor.kind!r}")
    d = Ac.shape[0]
    big = np.zeros((d + 1, d + 1))
    big[:d, :d] = Ac
    big[0, d] = 1.0
    E = scipy.linalg.expm(big * dt_s)
    F, G = E[:d, :d], E[:d, d]
    Q = np.zeros((d, d))
    Q[0, 0], Q[1, 1] = q_angle_deg2, q_bias_dps2
    H = np.zeros(d)
    H[2] = 1.0
    return F, G, Q, H


def _lag_output(F: np.ndarray, G: np.ndarray, theta_ol: np.ndarray, dt_s: float) -> np.ndarray:
    """``z_ol`` (the lag output) of the open-loop run, by one real IIR filter of the angle.

    With no bias, ``u_{k-1} = (theta_k - theta_{k-1}) / Ts``, so the lag states obey
    ``z_k = A z_{k-1} + B1 theta_k + B0 theta_{k-1}``; its transfer function to the
    first lag state is applied with :func:`scipy.signal.lfilter`, started at rest.
    """
    A = F[2:, 2:]
    B1 = G[2:] / dt_s
    B0 = F[2:, 0] - G[2:] / dt_s
    dz = A.shape[0]
    if dz == 1:
        a = np.array([1.0, -A[0, 0]])
        b = np.array([B1[0], B0[0]])
    else:
        # det(zI - A) and first row of adj(zI - A) (B1 z + B0)
        a = np.array([1.0, -(A[0, 0] + A[1, 1]), A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]])
        # adj row 0: [z - a11, a01]
        r0 = np.polymul([1.0, -A[1, 1]], [B1[0], B0[0]])
        r1 = np.polymul([A[0, 1]], [B1[1], B0[1]])
        b = np.polyadd(r0, r1)
        b = np.concatenate([np.zeros(3 - b.size), b])
    zi = lfilter_zi(b, a) * theta_ol[0]
    return lfilter(b, a, theta_ol, zi=zi)[0]


def _ramp_sums(u: np.ndarray, L: int) -> np.ndarray:
    """``R[s] = sum_{m=0}^{L-2} (L-1-m) u[s+m]`` for ``s = 0 .. n-L+1``, causally to the last bit.

    A recursion over running sums (``R[s+1] = R[s] + sum(u[s+1 .. s+L-1]) - (L-1) u[s]``) in
    sequential prefix sums: ``R[s]`` depends on ``u[: s+L-1]`` only -- an FFT convolution would
    mix every sample of its block (later ones too) into each output at the rounding level.
    O(n); on a 1 h, 1 kHz log with ``L = 300`` it agrees with the direct sums to 7e-11 deg once
    scaled by ``dt / L``.
    """
    m = u.size - L + 2
    if m <= 0:
        return np.zeros(0)
    c = np.empty(u.size + 1)
    c[0] = 0.0
    np.cumsum(u, out=c[1:])
    inc = c[L : L + m - 1] - c[1:m]                           # sum(u[s+1 .. s+L-1]), s = 0 .. m-2
    inc -= (L - 1) * u[: m - 1]
    r = np.empty(m)
    r[0] = float(np.dot(np.arange(L - 1, 0, -1, dtype=float), u[: L - 1]))
    np.cumsum(inc, out=r[1:])
    r[1:] += r[0]
    return r


def model_kalman(tilt_deg: np.ndarray, gyro_dps: np.ndarray, dt_s: float, sensor: SensorModel, A1_deg2: float,
                 q_angle_deg2: float, q_bias_dps2: float, tilt_new: np.ndarray | None = None,
                 p0_bias_dps2: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Delayed-horizon KF with the sensor's lag in the model.

    Parameters
    ----------
    tilt_deg, gyro_dps : numpy.ndarray
        Tilt (deg) and gyro (deg/s), shape (n,).
    dt_s : float
        Sample period, s.
    sensor : SensorModel
        The identified lag and pure delay.
    A1_deg2 : float
        Variance of each fused tilt sample, deg^2.
    q_angle_deg2, q_bias_dps2 : float
        Process-noise variances per sample, deg^2 and (deg/s)^2.
    tilt_new : numpy.ndarray or None
        Boolean mask of new tilt samples, shape (n,); None = every sample.
    p0_bias_dps2 : float
        Initial bias variance, (deg/s)^2.

    Returns
    -------
    theta_deg, bias_dps : numpy.ndarray
        Shape (n,) each.
    """
    tilt, gyro = as_signal_pair(tilt_deg, gyro_dps)
    check_kalman_params(A1_deg2, q_angle_deg2, q_bias_dps2)
    if not isinstance(sensor, SensorModel):
        raise ParamsError(f"model needs a SensorModel, got {type(sensor).__name__}")
    new = check_mask(tilt_new, tilt.size)
    N = delay_in_samples(sensor, dt_s)
    A1 = float(A1_deg2)
    theta_ol = tilt[0] + gyro_angle_increments(gyro, dt_s)
    if sensor.kind in ("first_order", "second_order"):
        F, G, Q, H = lag_state_model(sensor, dt_s, q_angle_deg2, q_bias_dps2)
        d = F.shape[0]
        v = np.zeros(d)
        v[0] = v[2] = 1.0
        P0 = A1 * np.outer(v, v)
        P0[1, 1] = p0_bias_dps2
        hx_ol = _lag_output(F, G, theta_ol, dt_s)
        return horizon_core(theta_ol, hx_ol, tilt, new, N, F, Q, H, A1, P0)
    F, Q, H = angle_bias_model(dt_s, q_angle_deg2, q_bias_dps2)
    P0 = np.diag([A1, float(p0_bias_dps2)])
    if sensor.kind == "none":
        return horizon_core(theta_ol, theta_ol, tilt, new, N, F, Q, H, A1, P0)
    L = window_length(sensor, dt_s)
    if L == 1:
        return horizon_core(theta_ol, theta_ol, tilt, new, N, F, Q, H, A1, P0)
    Nh = N + L - 1
    y = tilt.copy()
    if Nh < tilt.size:
        y[Nh:] = tilt[Nh:] - (dt_s / L) * _ramp_sums(gyro, L)[: tilt.size - Nh]
    Hm = np.array([1.0, -dt_s * (L - 1) / 2.0])
    R = A1 + q_angle_deg2 * (L - 1) * (2 * L - 1) / (6.0 * L)
    return horizon_core(theta_ol, theta_ol, y, new, Nh, F, Q, Hm, R, P0)
