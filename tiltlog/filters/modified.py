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
  over *blocks* until the pattern repeats, each block's interior in closed form (it is
  a plain KF with variance A2, see :func:`_finite_a2`); the states are then computed
  position by position within a block (vectorised across blocks), the block-to-block
  recursion by the engine.
* ``N = 0``: the standard KF on the new samples.
"""

from __future__ import annotations

import math

import numpy as np

from tiltlog.errors import ParamsError
from tiltlog.filters._engine import add_linear, kalman_updates
from tiltlog.filters._transient import solve_small
from tiltlog.filters._linear import affine_run, lti_run, matrix_powers, riccati_step, steady_state
from tiltlog.filters.base import as_signal_pair
from tiltlog.filters.complementary import complementary
from tiltlog.filters.horizon import horizon_core
from tiltlog.filters.angle_bias import angle_bias_model, check_kalman_params, check_mask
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
    FN = np.linalg.matrix_power(F, N)
    alpha, beta = kalman_updates(d, F, Q, H, float(A1_deg2), P0, N, FN)
    # e at k_{j+1} is the one-step prediction F^N e+_j (rows: angle, bias); zero at k_0 = 0
    add_linear(theta, bias, np.concatenate([[0.0], alpha]), np.concatenate([[0.0], beta]), k, float(F[0, 1]))
    return theta, bias


def _finite_a2(y, theta_ol, F, Q, H, A1, A2, P0, N):
    """Finite A2: block-periodic gains, states block by block (see module docstring).

    Gains: the interior of a block (samples ``bN + 1 .. bN + N-1``) is a plain KF with
    variance A2 every sample, so its priors follow in closed form from the block's first
    prior ``P_1`` through the A2 steady state ``Pb`` (``D = P_1 - Pb``):
    ``P_{1+m} = Pb + Ab^m D (I + O_m D)^-1 Ab^mT`` and eq. 32's product is its exact
    closed loop ``M = Ab^(N-1) (I + D O_(N-1))^-1`` (``Ab = F (I - Kb H)``,
    ``O_m = sum_{i<m} Ab^iT H^T H Ab^i / Sb``).  A loop over blocks (not samples) runs until
    a block's gains repeat the previous block's.  States: a loop over the N positions of a
    block, vectorised across blocks, and the block-to-block recursion by the engine.
    """
    n = y.size
    dim = 2
    eye = np.eye(dim)
    B = -(-n // N)                      # blocks [bN, (b+1)N), the last one maybe partial
    d = y - theta_ol                    # normal updates: measurement of theta_k
    # ---- interior closed form (shared by every block)
    Pb, Kb, Sb = steady_state(F, Q, H, A2)
    Ab = F @ (eye - np.outer(Kb, H))
    pw = matrix_powers(Ab, N)                                  # Ab^m, m = 0..N-1
    h = np.tensordot(pw, H, axes=([1], [0]))                   # (N, dim): H Ab^m
    Ob = np.zeros((N, dim, dim))
    if N > 1:
        np.cumsum(h[:-1, :, None] * h[:-1, None, :], axis=0, out=Ob[1:])
    Ob /= Sb
    PbH = Pb @ H
    Kn = np.zeros((B, N, dim))          # normal gains (row r = 0 unused for b >= 1)
    MFK = np.zeros((B, dim))            # delayed-correction gain at the instant b N (b >= 1)
    b_conv = B
    P, Kn[0, 0], _ = riccati_step(P0, H, A2)        # k = 0: a normal update
    Ps_prev = None
    M_prev = eye
    Mb = np.empty((B, dim, dim))        # eq. 32's product over block b's interior
    for b in range(B):
        if b >= 1:                                  # instant: Larsen's correction (P is the prior here)
            _, Kd, S = riccati_step(Ps_prev, H, A1)
            MFK[b] = M_prev @ F @ Kd
            P = P - np.outer(MFK[b], MFK[b]) * S
            P = 0.5 * (P + P.T)
        Ps_prev = P.copy()
        D = F @ P @ F.T + Q - Pb                   # prior at r = 1 minus the steady prior
        Mm = (Ob.reshape(N * dim, dim) @ D).reshape(N, dim, dim)
        Mm[:, 0, 0] += 1.0
        Mm[:, 1, 1] += 1.0                          # I + O_m D
        sol = solve_small(Mm, h[:, :, None])[:, :, 0]         # (I + O_m D)^-1 H^T-part
        Xh = sol @ D.T                                          # X_m h_m^T = D sol
        PH = PbH + np.einsum("mab,mb->ma", pw, Xh)             # P_{1+m} H^T
        if N > 1:
            Kn[b, 1:] = PH[:N - 1] / (PH[:N - 1] @ H + A2)[:, None]
        X_end = D @ np.linalg.inv(Mm[N - 1])                   # m = N - 1: the next instant's prior
        P = Pb + pw[N - 1] @ X_end @ pw[N - 1].T
        P = 0.5 * (P + P.T)
        M_prev = pw[N - 1] @ np.linalg.inv(eye + D @ Ob[N - 1])   # prod_{i=1}^{N-1} F (I - K_{k-i} H)
        Mb[b] = M_prev
        if b >= 3:
            tol = 1e-14
            a_now = np.concatenate([Kn[b, 1:].ravel(), MFK[b]])
            a_before = np.concatenate([Kn[b - 1, 1:].ravel(), MFK[b - 1]])
            if np.abs(a_now - a_before).max() <= tol * max(np.abs(a_now).max(), 1e-300):
                b_conv = b + 1
                break
    if b_conv < B:
        Kn[b_conv:] = Kn[b_conv - 1]
        MFK[b_conv:] = MFK[b_conv - 1]
    # ---- states: positions r = 1..N-1 of every block, vectorised across blocks
    #      (blocks before b_conv with their own gains, the rest with the repeating pattern)
    pad = B * N - n
    ddT = _transpose(np.concatenate([d, np.zeros(pad)]).reshape(B, N))               # (N, B)
    f = F[0, 1]
    nt = min(b_conv, B)
    Kpat = Kn[nt - 1]
    KA = np.ascontiguousarray(Kn[:nt].transpose(1, 2, 0))                            # (N, dim, nt)

    def run(c0, c1, out_th=None, out_b=None):
        """e <- (I - K H) F e + K d over r = 1..N-1 (H = [1, 0], F = [[1, f], [0, 1]]), in place."""
        ca0, ca1, cb0, cb1 = c0[:nt], c1[:nt], c0[nt:], c1[nt:]
        tb, ib = np.empty(B - nt), np.empty(B - nt)
        for r in range(1, N):
            dr = ddT[r]
            t = ca0 + f * ca1                        # angle after the prediction
            inn = dr[:nt] - t
            ca0[:] = t + KA[r, 0] * inn
            ca1 += KA[r, 1] * inn
            if B > nt:
                np.multiply(cb1, f, out=tb)
                tb += cb0
                np.subtract(dr[nt:], tb, out=ib)
                np.multiply(ib, Kpat[r, 0], out=cb0)
                cb0 += tb
                ib *= Kpat[r, 1]
                cb1 += ib
            if out_th is not None:
                out_th[r] = c0
                out_b[r] = c1

    # pass 1: zero-start interior response at the block end
    c0 = np.zeros(B)
    c1 = np.zeros(B)
    run(c0, c1)
    # ---- block to block: E_{b+1} = (F Phi_b - MFK_{b+1} H) E_b + F c_b + MFK_{b+1} d'_{(b+1)N},
    #      with F Phi_b = M_b F (Phi_b = prod (I - K H) F over the interior, M_b = eq. 32's product)
    E = np.zeros((B, dim))
    E[0] = Kn[0, 0] * d[0]
    if B > 1:
        Mb[nt:] = Mb[nt - 1]
        kk = np.arange(1, B) * N
        dprime = y[kk] - theta_ol[kk - N]
        A_blk = Mb[:-1] @ F - MFK[1:, :, None] * H[None, None, :]
        cN = np.stack([c0[:-1], c1[:-1]], axis=1)
        w = cN @ F.T + MFK[1:] * dprime[:, None]
        nt2 = min(b_conv, B - 1)
        E_rest = affine_run(A_blk[:nt2], w[:nt2], E[0])
        if nt2 < B - 1:
            E_rest = np.concatenate([E_rest, lti_run(A_blk[nt2], w[nt2:], E_rest[-1])])
        E[1:] = E_rest
    # pass 2: the states themselves from E_b
    e_th = np.empty((N, B))
    e_b = np.empty((N, B))
    c0, c1 = E[:, 0].copy(), E[:, 1].copy()
    e_th[0], e_b[0] = c0, c1
    run(c0, c1, e_th, e_b)
    e_th = _transpose(e_th).reshape(B * N)[:n]
    e_b = _transpose(e_b).reshape(B * N)[:n]
    return theta_ol + e_th, e_b


def _transpose(a, rows=64):
    """Contiguous transpose of a large 2-D array, in cache-sized row strips (several times faster)."""
    out = np.empty((a.shape[1], a.shape[0]))
    for i in range(0, a.shape[0], rows):
        out[:, i:i + rows] = a[i:i + rows].T
    return out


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
