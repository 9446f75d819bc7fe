"""The shared Kalman engine: a linear KF evaluated only at its update instants.

Every Kalman-type filter here (kf, horizon, model, mkf, paper) is written in
*error-state* form around the open-loop prediction ``x_ol`` (the model run from the
initial state with the gyro and no measurement):  ``x_hat = x_ol + e``.  Between
updates ``e`` only propagates (``e_k = F e_{k-1}``: the gyro is already in
``x_ol``); at update ``j`` (sample ``idx_j``) it is corrected with the deviation
``d_j = y_j - H x_ol``.  So the data enter only through ``d`` and the whole filter
is a linear recursion at the update instants:

``e-_j = F^g_j e+_{j-1}``,   ``e+_j = e-_j + K_j (d_j - H e-_j)``.

:func:`kalman_updates` solves it exactly without a loop over updates:

* gaps that end up repeating a pattern (constant spacing, a 75 Hz tilt held on a 1 kHz
  grid): a few irregular leading gaps by an exact loop, then the periodic steady-state
  filter plus the closed-form start-up transient (:mod:`tiltlog.filters._periodic`,
  :mod:`tiltlog.filters._transient`);
* gaps that never settle into a pattern (quantised repeats, rests, clock jitter): the
  blocked associative-element scheme of :mod:`tiltlog.filters._irregular`.

The states at every sample are filled in from those at the updates by
:mod:`tiltlog.filters._fill`.
"""

from __future__ import annotations

import numpy as np

from tiltlog.filters._fill import add_linear, angle_bias_block, fill_linear, fill_states
from tiltlog.filters._irregular import irregular_updates
from tiltlog.filters._linear import discrete_noise_sum, riccati_step, skinny_matmul
from tiltlog.filters._periodic import periodic_reference, periodic_updates

__all__ = ["kalman_updates", "fill_states", "fill_linear", "add_linear", "angle_bias_block", "prior_at",
           "periodic_reference"]

#: Longest irregular prefix handled by an exact loop before the periodic fast path.
_PREFIX_MAX = 2048


def prior_at(F: np.ndarray, Q: np.ndarray, P0: np.ndarray, k: int) -> np.ndarray:
    """Covariance after ``k`` prediction steps from ``P0`` (no measurement)."""
    Fk = np.linalg.matrix_power(F, k)
    return Fk @ P0 @ Fk.T + discrete_noise_sum(F, Q, k)


def kalman_updates(d: np.ndarray, F: np.ndarray, Q: np.ndarray, H: np.ndarray, R: float,
                   P_first: np.ndarray, gaps: np.ndarray | int, C: np.ndarray) -> np.ndarray:
    """Chosen combinations ``C e+_j`` of the posterior error state at every update.

    Parameters
    ----------
    d : numpy.ndarray
        Measurement deviations ``y_j - H x_ol(idx_j)``, shape (U,).
    F, Q : numpy.ndarray
        One-sample transition and process noise, shape (dim, dim).
    H : numpy.ndarray
        Measurement row, shape (dim,).
    R : float
        Measurement variance.
    P_first : numpy.ndarray
        Prior covariance at the first update, shape (dim, dim).
    gaps : numpy.ndarray or int
        ``idx_j - idx_{j-1}`` for ``j = 1..U-1``, shape (U-1,), integers >= 1; or one integer
        when the spacing is constant.
    C : numpy.ndarray
        Output rows, shape (k, dim).

    Returns
    -------
    numpy.ndarray
        ``C e+_j``, shape (k, U).
    """
    d = np.asarray(d, dtype=float)
    C = np.atleast_2d(np.asarray(C, dtype=float))
    U = d.shape[0]
    dim = F.shape[0]
    if U == 0:
        return np.zeros((C.shape[0], 0))
    if np.ndim(gaps) == 0:                 # one constant gap
        g = int(gaps)
        if g < 1:
            raise ValueError(f"update gaps must be >= 1, got {g}")
        pat, j0 = np.array([g], dtype=np.int64), 0
        gap_arr = np.zeros(0, dtype=np.int64)  # U == 1 has no gaps; U >= 2 runs the periodic path, which reads none
    else:
        gap_arr = np.asarray(gaps, dtype=np.int64)
        pat, j0 = _repeating_tail(gap_arr) if gap_arr.size else (np.array([1]), 0)
    if pat is None or j0 > _PREFIX_MAX or U - j0 < 2 * pat.size:
        return skinny_matmul(C, irregular_updates(d, F, Q, H, R, P_first, gap_arr).T)
    if not j0:
        return periodic_updates(d, F, Q, H, R, P_first, np.zeros(dim), pat, C)
    out = np.empty((C.shape[0], U))
    e_pre, P, e_init = _exact_loop(d[:j0], F, Q, H, R, P_first, gap_arr[:j0])
    out[:, :j0] = C @ e_pre.T
    out[:, j0:] = periodic_updates(d[j0:], F, Q, H, R, P, e_init, pat, C)
    return out


def _repeating_tail(gaps):
    """``(pattern, j0)``: ``gaps[j0:]`` repeats ``pattern``; ``(None, 0)`` when the tail does not repeat."""
    p = _period(gaps)
    if not p:
        return None, 0
    bad = np.flatnonzero(gaps[p:] != gaps[:-p])
    j0 = int(bad[-1]) + 1 if bad.size else 0
    return gaps[j0:j0 + p].copy(), j0


def _exact_loop(d, F, Q, H, R, P, gaps):
    """The plain KF over a few updates; returns posteriors, and prior covariance and state at the next update."""
    J, dim = d.shape[0], F.shape[0]
    e_post = np.empty((J, dim))
    e = np.zeros(dim)
    for j in range(J):
        if j:
            Fg = np.linalg.matrix_power(F, int(gaps[j - 1]))
            P = Fg @ P @ Fg.T + discrete_noise_sum(F, Q, int(gaps[j - 1]))
            e = Fg @ e
        P, K, _ = riccati_step(P, H, R)
        e = e + K * (d[j] - H @ e)
        e_post[j] = e
    g = int(gaps[J - 1])
    Fg = np.linalg.matrix_power(F, g)
    return e_post, Fg @ P @ Fg.T + discrete_noise_sum(F, Q, g), Fg @ e


def _period(gaps, pmax=64):
    """Period of the tail of ``gaps`` (the last half), or 0 when not periodic."""
    n = gaps.size
    tail = gaps[n // 2:]
    for p in range(1, min(pmax, tail.size // 2) + 1):
        if np.array_equal(tail[p:], tail[:-p]):
            return p
    return 0
