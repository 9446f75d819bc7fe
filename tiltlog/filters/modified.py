"""The paper's modified Kalman filter (eq. 26-33, Fig. 6) and its full scheme (Fig. 9).

Update instants are ``k = N, 2N, ...``; the sample ``y_k`` there measures
``theta_{k-N}`` with variance A1 and corrects the current estimate (eq. 30-31)::

    x_k+ = x_k- + M F K_{k-N} (y_k - H x_{k-N}),   M = prod_{i=1}^{N-1} F (I - K_{k-i} H)

``x_{k-N}`` and ``P_{k-N}`` are the estimate and covariance held at ``k - N`` (after
its own update), ``K_{k-N} = P_{k-N} H^T / S``, ``S = H P_{k-N} H^T + A1``, and the
covariance gets Larsen's correction ``P_k <- P_k - M F K S K^T F^T M^T``.

* ``A2 = inf`` (default): no update between instants, ``M = F^(N-1)`` (eq. 33).  The
  filter is then exactly a standard KF on the decimated axis ``k_j = jN`` whose
  measurement ``y_{k_{j+1}}`` refers to ``k_j``; its one-step prediction is the
  estimate at ``k_{j+1}``, and between instants the gyro is integrated.  Solved by
  the shared engine without a loop.
* finite ``A2``: every other sample is a normal KF update of ``theta_k`` with
  variance A2 and ``M`` is the general product of eq. 32 over the stored gains.  The
  gains (a block-periodic pattern after the start-up) are computed once by a loop
  over samples until the pattern repeats; the states are then computed block by
  block (vectorised across blocks), the block-to-block recursion by the engine.
* ``N = 0``: the standard KF on the new samples.
"""

from __future__ import annotations

import math

import numpy as np

from tiltlog.errors import ParamsError
from tiltlog.filters._engine import fill_states, kalman_updates
from tiltlog.filters._linear import affine_run, lti_run, riccati_step
from tiltlog.filters.base import as_signal_pair
from tiltlog.filters.complementary import complementary
from tiltlog.filters.horizon import horizon_core
from tiltlog.filters.kalman import angle_bias_model, check_kalman_params, check_mask
from tiltlog.filters.simple import gyro_angle_increments

__all__ = ["modified_kalman", "paper_scheme"]


def modified_kalman(y_deg: np.ndarray, gyro_dps: np.ndarray, dt_s: float, A1_deg2: float, q_angle_deg2: float,
                    q_bias_dps2: float, delay_samples: int, A2_deg2: float = math.inf,
                    tilt_new: np.ndarray | None = None, p0_bias_dps2: float = 1.0
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The modified KF (eq. 30-33) on a delayed measurement ``y_deg``.

    Parameters
    ----------
    y_deg : numpy.ndarray
        The delayed angle measurement (raw tilt for ``mkf``, the complementary
        filter's output for ``paper``), deg, shape (n,).
    gyro_dps : numpy.ndarray
        Gyro rate, deg/s, shape (n,).
    dt_s : float
        Sample period, s.
    A1_deg2, A2_deg2 : float
        Measurement variance at and between the update instants, deg^2.
    q_angle_deg2, q_bias_dps2 : float
        Process-noise variances per sample, deg^2 and (deg/s)^2.
    delay_samples : int
        N, the update period and the delay, samples.
    tilt_new : numpy.ndarray or None
        Used only for N = 0 (standard KF on the new samples); None = every sample.
    p0_bias_dps2 : float
        Initial bias variance, (deg/s)^2.

    Returns
    -------
    theta_deg, bias_dps : numpy.ndarray
        Shape (n,) each.
    """
    y, gyro = as_signal_pair(y_deg, gyro_dps)
    check_kalman_params(A1_deg2, q_angle_deg2, q_bias_dps2)
    if not A2_deg2 > 0:
        raise ParamsError(f"A2_deg2 must be > 0 (inf for none), got {A2_deg2!r}")
    N = int(delay_samples)
    if N < 0:
        raise ParamsError(f"delay_samples must be >= 0, got {delay_samples!r}")
    n = y.size
    F, Q, H = angle_bias_model(dt_s, q_angle_deg2, q_bias_dps2)
    P0 = np.diag([float(A1_deg2), float(p0_bias_dps2)])
    theta_ol = y[0] + gyro_angle_increments(gyro, dt_s)
    if N == 0:
        return horizon_core(theta_ol, theta_ol, y, check_mask(tilt_new, n), 0, F, Q, H, float(A1_deg2), P0)
    if math.isfinite(A2_deg2):
        return _finite_a2(y, theta_ol, F, Q, H, float(A1_deg2), float(A2_deg2), P0, N)
    k = np.arange(0, n, N)
    J = k.size - 1
    theta, bias = theta_ol.copy(), np.zeros(n)
    if J == 0:
        return theta, bias
    d = y[k[1:]] - theta_ol[k[:-1]]
    _, e_post = kalman_updates(d, F, Q, H, float(A1_deg2), P0, np.full(J - 1, N))
    FN = np.linalg.matrix_power(F, N)
    e = np.zeros((J + 1, 2))
    e[1:] = e_post @ FN.T
    e_th, e_b = fill_states(e, k, n, F)
    return theta + e_th, bias + e_b


def _finite_a2(y, theta_ol, F, Q, H, A1, A2, P0, N):
    """Finite A2: block-periodic gains, states block by block (see module docstring)."""
    n = y.size
    dim = 2
    I = np.eye(dim)
    B = -(-n // N)                      # blocks [bN, (b+1)N), the last one maybe partial
    d = y - theta_ol                    # normal updates: measurement of theta_k
    # ---- gains: loop over samples until a block repeats the previous one
    Kn = np.zeros((B, N, dim))          # normal gains (row r = 0 unused for b >= 1)
    MFK = np.zeros((B, dim))            # delayed-correction gain at the instant b N (b >= 1)
    P = P0.copy()
    Ps_prev = None                      # covariance held at the previous instant
    b_conv = B
    M_prev = I
    for b in range(B):
        for r in range(N):
            kk = b * N + r
            if kk:
                P = F @ P @ F.T + Q
            if r == 0 and b >= 1:
                _, Kd, S = riccati_step(Ps_prev, H, A1)
                MFK[b] = M_prev @ F @ Kd
                P = P - np.outer(MFK[b], MFK[b]) * S
                P = 0.5 * (P + P.T)
            else:
                P, Kn[b, r], _ = riccati_step(P, H, A2)
            if r == 0:
                Ps_prev_next = P.copy()
        # M = prod_{i=1}^{N-1} F (I - K_{k-i} H) for the next instant: leftmost factor is the latest sample
        M_prev = I
        for r in range(1, N):
            M_prev = F @ (I - np.outer(Kn[b, r], H)) @ M_prev
        Ps_prev = Ps_prev_next
        if b >= 3:
            tol = 1e-15
            a_now = np.concatenate([Kn[b, 1:].ravel(), MFK[b]])
            a_before = np.concatenate([Kn[b - 1, 1:].ravel(), MFK[b - 1]])
            same = np.abs(a_now - a_before).max() <= tol * max(np.abs(a_now).max(), 1e-300)
            if same:
                b_conv = b + 1
                break
    if b_conv < B:
        Kn[b_conv:] = Kn[b_conv - 1]
        MFK[b_conv:] = MFK[b_conv - 1]
    # ---- within each block: e_{bN+r} = Phi_{b,r} E_b + c_{b,r}, r = 0..N-1
    pad = B * N - n
    dd = np.concatenate([d, np.zeros(pad)]).reshape(B, N)
    A_r = I[None] - Kn[:, :, :, None] * H[None, None, None, :]      # (B, N, dim, dim): I - K H
    A_r = A_r @ F                                                    # (I - K_r H) F
    Phi = np.empty((B, N, dim, dim))
    c = np.empty((B, N, dim))
    Phi[:, 0] = I
    c[:, 0] = 0.0
    for r in range(1, N):
        Phi[:, r] = A_r[:, r] @ Phi[:, r - 1]
        c[:, r] = np.einsum("bij,bj->bi", A_r[:, r], c[:, r - 1]) + Kn[:, r] * dd[:, r, None]
    # ---- block to block: E_{b+1} = (F Phi_{N-1} - MFK H) E_b + F c_{N-1} + MFK d'_{(b+1)N}
    E = np.zeros((B, dim))
    E[0] = Kn[0, 0] * d[0]
    if B > 1:
        kk = np.arange(1, B) * N
        dprime = y[kk] - theta_ol[kk - N]
        A_blk = np.einsum("ij,bjk->bik", F, Phi[:-1, N - 1]) - MFK[1:, :, None] * H[None, None, :]
        w = np.einsum("ij,bj->bi", F, c[:-1, N - 1]) + MFK[1:] * dprime[:, None]
        nt = min(b_conv, B - 1)
        E_rest = affine_run(A_blk[:nt], w[:nt], E[0])
        if nt < B - 1:
            E_rest = np.concatenate([E_rest, lti_run(A_blk[nt], w[nt:], E_rest[-1])])
        E[1:] = E_rest
    e = np.einsum("brij,bj->bri", Phi, E) + c
    e = e.reshape(B * N, dim)[:n]
    return theta_ol + e[:, 0], e[:, 1]


def paper_scheme(tilt_deg: np.ndarray, gyro_dps: np.ndarray, dt_s: float, beta_rad_s: float, A1_deg2: float,
                 q_angle_deg2: float, q_bias_dps2: float, delay_samples: int, A2_deg2: float = math.inf,
                 p0_bias_dps2: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Fig. 9: complementary pre-filter (eq. 34-35) feeding the modified KF (eq. 30-33).

    Parameters as in :func:`tiltlog.filters.complementary.complementary` and
    :func:`modified_kalman`; the pre-filter's output (every sample) is the post-filter's ``y``.

    Returns
    -------
    theta_deg, bias_dps : numpy.ndarray
        Shape (n,) each.
    """
    y = complementary(tilt_deg, gyro_dps, dt_s, beta_rad_s, delay_samples)
    return modified_kalman(y, gyro_dps, dt_s, A1_deg2, q_angle_deg2, q_bias_dps2, delay_samples,
                           A2_deg2=A2_deg2, tilt_new=None, p0_bias_dps2=p0_bias_dps2)
