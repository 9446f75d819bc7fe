"""Fast linear recursions behind the filters (no per-sample Python loop).

* :func:`lti_run` -- ``x_j = A x_{j-1} + w_j`` for a constant ``A``: a complex Schur
  decomposition ``A = Z T Z^H`` (``Z`` unitary, so well conditioned even for
  near-repeated poles) turns it into ``d`` first-order recursions solved by
  :func:`scipy.signal.lfilter` by back substitution.
* :func:`affine_run` -- ``x_j = A_j x_{j-1} + w_j`` with time-varying ``A_j``: a plain
  loop for short stretches, a log-depth (Hillis-Steele) scan of affine maps otherwise.
* :func:`riccati_lti` -- the prior-covariance sequence of a time-invariant Kalman
  filter from any initial covariance, in closed form (vectorised), using the
  stabilising DARE solution ``P`` and the deviation identity
  ``D_j = Ab^j D_0 (I + O_j D_0)^{-1} Ab^jT`` with ``Ab = F (I - K H)`` and
  ``O_j = sum_{i<j} Ab^iT H^T S^-1 H Ab^i`` (``D_j = P_j - P``).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from scipy.signal import lfilter

from tiltlog.errors import ParamsError

__all__ = ["lti_run", "affine_run", "matrix_powers", "steady_state", "riccati_step", "discrete_noise_sum", "skinny_matmul"]

#: Below this many steps :func:`affine_run` loops in Python (cheaper than a scan).
_LOOP_MAX = 256


def lti_run(A: np.ndarray, w: np.ndarray, x_init: np.ndarray) -> np.ndarray:
    """Run ``x_j = A x_{j-1} + w_j`` for ``j = 0..J-1`` from ``x_{-1} = x_init``.

    Parameters
    ----------
    A : numpy.ndarray
        Constant state matrix, shape (d, d).
    w : numpy.ndarray
        Drive, shape (J, d).
    x_init : numpy.ndarray
        State before the first step, shape (d,).

    Returns
    -------
    numpy.ndarray
        States, shape (J, d).
    """
    A = np.asarray(A, dtype=float)
    d = A.shape[0]
    J = w.shape[0]
    if J == 0:
        return np.zeros((0, d))
    T, Z = scipy.linalg.schur(A, output="real")
    real = d == 1 or np.all(np.abs(np.diag(T, -1)) == 0.0)
    if not real:
        T, Z = scipy.linalg.schur(A, output="complex")
    zw = w @ Z.conj()                      # rows: Z^H w_j
    z0 = Z.conj().T @ np.asarray(x_init, dtype=float)
    z = np.empty_like(zw)
    for i in range(d - 1, -1, -1):
        drive = zw[:, i].copy()
        for m in range(i + 1, d):
            if T[i, m] != 0.0:
                drive[0] += T[i, m] * z0[m]
                drive[1:] += T[i, m] * z[:-1, m]
        lam = T[i, i]
        z[:, i] = lfilter([1.0], [1.0, -lam], drive, zi=[lam * z0[i]])[0]
    x = z @ Z.T
    return np.ascontiguousarray(x.real if np.iscomplexobj(x) else x)


def affine_run(A: np.ndarray, w: np.ndarray, x_init: np.ndarray) -> np.ndarray:
    """Run ``x_j = A_j x_{j-1} + w_j`` with time-varying ``A_j``.

    Parameters
    ----------
    A : numpy.ndarray
        Shape (J, d, d).
    w : numpy.ndarray
        Shape (J, d).
    x_init : numpy.ndarray
        Shape (d,).

    Returns
    -------
    numpy.ndarray
        States, shape (J, d).
    """
    J, d = w.shape
    x = np.empty((J, d))
    if J <= _LOOP_MAX:
        prev = np.asarray(x_init, dtype=float)
        for j in range(J):
            prev = A[j] @ prev + w[j]
            x[j] = prev
        return x
    M = np.array(A, dtype=float)
    v = np.array(w, dtype=float)
    v[0] += M[0] @ x_init
    s = 1
    while s < J:
        # compose (M_j, v_j) o (M_{j-s}, v_{j-s}) for j >= s
        v[s:] = v[s:] + np.einsum("jab,jb->ja", M[s:], v[:-s])
        M[s:] = M[s:] @ M[:-s]
        s *= 2
    return v


def matrix_powers(A: np.ndarray, count: int) -> np.ndarray:
    """``A^0 .. A^(count-1)``, shape (count, d, d), by doubling (log2(count) batched products)."""
    d = A.shape[0]
    out = np.empty((max(count, 1), d, d))
    out[0] = np.eye(d)
    filled, Ap = 1, np.array(A, dtype=float)
    while filled < count:
        m = min(filled, count - filled)
        out[filled:filled + m] = out[:m] @ Ap
        filled += m
        Ap = Ap @ Ap
    return out[:count]


def discrete_noise_sum(F: np.ndarray, Q: np.ndarray, g: int) -> np.ndarray:
    """``sum_{i<g} F^i Q F^iT``: process noise accumulated over ``g`` prediction steps."""
    out = np.zeros_like(Q)
    for _ in range(g):
        out = F @ out @ F.T + Q
    return out


def riccati_step(P: np.ndarray, H: np.ndarray, R: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Measurement update of a scalar measurement: ``(P_post, K, S)`` from the prior ``P``."""
    PH = P @ H
    S = float(H @ PH) + R
    K = PH / S
    Pp = P - np.outer(K, K) * S
    return 0.5 * (Pp + Pp.T), K, S


def steady_state(F: np.ndarray, Q: np.ndarray, H: np.ndarray, R: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Stabilising prior covariance ``P``, gain ``K = P H^T / S`` and ``S`` of a time-invariant KF.

    Raises
    ------
    ParamsError
        When the DARE has no stabilising solution (e.g. a zero process noise).
    """
    d = F.shape[0]
    try:
        P = scipy.linalg.solve_discrete_are(F.T, H.reshape(d, 1), Q, np.array([[R]]))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ParamsError(f"no steady-state Kalman gain for these parameters ({exc}); "
                          "are q_angle_deg2 and q_bias_dps2 > 0?") from None
    P = 0.5 * (P + P.T)
    for _ in range(3):  # polish the solver's rounding with fixed-point steps
        Pp, _, _ = riccati_step(P, H, R)
        P = F @ Pp @ F.T + Q
        P = 0.5 * (P + P.T)
    _, K, S = riccati_step(P, H, R)
    return P, K, S


def skinny_matmul(W: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """``W @ Y`` for a small inner dimension (the states) and a long one (the samples), as a sum of
    scaled rows: no BLAS call, so no BLAS threads (a multi-threaded BLAS spends more than it gains on
    such products on a shared machine; the default environment has one thread per core)."""
    W = np.asarray(W)
    Y = np.asarray(Y)
    if W.ndim == 1:
        return skinny_matmul(W[None], Y)[0]
    out = W[:, :1] * Y[0]
    for j in range(1, W.shape[1]):
        out += W[:, j:j + 1] * Y[j]
    return out
