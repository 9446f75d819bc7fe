"""The shared Kalman engine: a linear KF evaluated only at its update instants.

Every Kalman-type filter here (kf, horizon, model, mkf, paper) is written in
*error-state* form around the open-loop prediction ``x_ol`` (the model run from the
initial state with the gyro and no measurement):  ``x_hat = x_ol + e``.  Between
updates ``e`` only propagates (``e_k = F e_{k-1}``: the gyro is already in
``x_ol``); at update ``j`` (sample ``idx_j``) it is corrected with the deviation
``d_j = y_j - H x_ol``.  So the data enter only through ``d`` and the whole filter
is a linear recursion at the update instants:

``e-_j = F^g e+_{j-1}``,   ``e+_j = e-_j + K_j (d_j - H e-_j)``.

Constant spacing ``g`` (the common case) is solved exactly without a loop: the
steady-state filter is run by :func:`tiltlog.filters._linear.lti_run`, and the
start-up transient (``P_0 != P_ss``) is added as the closed-form correction

``e-_j = e-ss_j + Ab^j X_j z_j``,  ``X_j = D0 (I + O_j D0)^-1``,
``z_j = sum_{i<j} (H Ab^i)^T nu_i / S``,  ``O_j = sum_{i<j} (H Ab^i)^T (H Ab^i) / S``,

(``Ab = F^g (I - K H)``, ``D0 = P_0 - P_ss``, ``nu`` the steady filter's
innovations): the exact KF equals the steady-state one plus the Bayesian estimate
of the initial-state part of its error, which its innovations reveal through
``H Ab^i``.  Irregular spacing falls back to an exact gain loop over the updates
(with a periodic-pattern shortcut) and a log-depth scan for the states.
"""

from __future__ import annotations

import numpy as np

from tiltlog.filters._linear import affine_run, discrete_noise_sum, lti_run, matrix_powers, riccati_step, steady_state

__all__ = ["kalman_updates", "fill_states", "prior_at"]

#: The transient correction is dropped once every entry of Ab^j is below this.
_TRANSIENT_TOL = 1e-15


def prior_at(F: np.ndarray, Q: np.ndarray, P0: np.ndarray, k: int) -> np.ndarray:
    """Covariance after ``k`` prediction steps from ``P0`` (no measurement)."""
    Fk = np.linalg.matrix_power(F, k)
    return Fk @ P0 @ Fk.T + discrete_noise_sum(F, Q, k)


def kalman_updates(d: np.ndarray, F: np.ndarray, Q: np.ndarray, H: np.ndarray, R: float,
                   P_first: np.ndarray, gaps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Error states before and after each update.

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
    gaps : numpy.ndarray
        ``idx_j - idx_{j-1}`` for ``j = 1..U-1``, shape (U-1,), integers >= 1.

    Returns
    -------
    e_prior, e_post : numpy.ndarray
        Shape (U, dim) each.
    """
    U = d.shape[0]
    dim = F.shape[0]
    if U == 0:
        return np.zeros((0, dim)), np.zeros((0, dim))
    if gaps.size == 0 or gaps.min() == gaps.max():
        g = int(gaps[0]) if gaps.size else 1
        return _constant_gap(d, np.linalg.matrix_power(F, g), discrete_noise_sum(F, Q, g), H, R, P_first)
    return _irregular(d, F, Q, H, R, P_first, np.asarray(gaps, dtype=np.int64))


def _constant_gap(d, Fg, Qg, H, R, P_first):
    U = d.shape[0]
    dim = Fg.shape[0]
    Pss, Kss, Sss = steady_state(Fg, Qg, H, R)
    Ab = Fg @ (np.eye(dim) - np.outer(Kss, H))
    w = np.zeros((U, dim))
    w[1:] = d[:-1, None] * (Fg @ Kss)[None, :]
    e_prior = lti_run(Ab, w, np.zeros(dim))
    D0 = P_first - Pss
    Jc = _transient_length(Ab, U) if np.abs(D0).max() > 0 else 0
    if Jc == 0:
        inn = d - e_prior @ H
        e_prior_out = e_prior
        e_post = e_prior + inn[:, None] * Kss[None, :]
        return e_prior_out, e_post
    nu = d[:Jc] - e_prior[:Jc] @ H
    pw = matrix_powers(Ab, Jc)                            # (Jc, dim, dim): Ab^j
    h = H @ pw                                            # (Jc, dim): H Ab^j
    O = np.empty((Jc, dim, dim))
    O[0] = 0.0
    np.cumsum(h[:-1, :, None] * h[:-1, None, :], axis=0, out=O[1:])
    O /= Sss
    z = np.empty((Jc, dim))
    z[0] = 0.0
    np.cumsum(h[:-1] * nu[:-1, None], axis=0, out=z[1:])
    z /= Sss
    M = O @ D0                                            # I + O_j D0, X_j = D0 M_j^-1
    M[:, range(dim), range(dim)] += 1.0
    rhs = np.stack([z, h], axis=2)                        # (Jc, dim, 2)
    sol = _solve_small(M, rhs)
    Xv = np.einsum("ab,jbk->jak", D0, sol)                # [X_j z_j, X_j h_j^T]
    AXv = pw @ Xv                                         # (Jc, dim, 2)
    e_prior[:Jc] += AXv[:, :, 0]
    PH = (Pss @ H)[None, :] + AXv[:, :, 1]               # P_j H^T
    K = PH / ((PH @ H) + R)[:, None]
    inn = d - e_prior @ H
    e_post = e_prior.copy()
    e_post[:Jc] += K * inn[:Jc, None]
    e_post[Jc:] += inn[Jc:, None] * Kss[None, :]
    return e_prior, e_post


def _solve_small(M, rhs):
    """Batched solve of tiny systems; explicit inverse for 2x2 (much faster than LAPACK calls)."""
    if M.shape[1] == 2:
        a, b, c, e = M[:, 0, 0], M[:, 0, 1], M[:, 1, 0], M[:, 1, 1]
        det = a * e - b * c
        r0, r1 = rhs[:, 0], rhs[:, 1]
        out = np.empty_like(rhs)
        out[:, 0] = (e[:, None] * r0 - b[:, None] * r1) / det[:, None]
        out[:, 1] = (a[:, None] * r1 - c[:, None] * r0) / det[:, None]
        return out
    return np.linalg.solve(M, rhs)


def _transient_length(Ab, U):
    """Smallest j (capped at U) with every entry of Ab^i below the tolerance for i >= j.

    Found by repeated squaring and a binary search over exponents (a few 4x4 products).
    """
    def small(A):
        return np.abs(A).max() < _TRANSIENT_TOL

    squares = [np.array(Ab, dtype=float)]
    while not small(squares[-1]):
        if 2 ** (len(squares) - 1) >= U:
            return U
        squares.append(squares[-1] @ squares[-1])
    # binary search: largest j with Ab^j not small, built from the squares
    j, A = 0, np.eye(Ab.shape[0])
    for m in range(len(squares) - 2, -1, -1):
        cand = A @ squares[m]
        if not small(cand):
            j, A = j + 2 ** m, cand
    return min(j + 1 + 8, U)       # a few extra steps against non-monotone decay


def _irregular(d, F, Q, H, R, P_first, gaps):
    U = d.shape[0]
    dim = F.shape[0]
    cache = {}

    def trans(g):
        if g not in cache:
            cache[g] = (np.linalg.matrix_power(F, g), discrete_noise_sum(F, Q, g))
        return cache[g]

    period = _period(gaps)
    # first update index from which the gaps repeat with this period
    if period:
        bad = np.flatnonzero(gaps[period:] != gaps[:-period])
        periodic_from = int(bad[-1]) + 2 if bad.size else 0
    K = np.empty((U, dim))
    P = P_first
    tol = 1e-15
    j_conv = U
    eye = np.eye(dim)
    for j in range(U):
        if j:
            Fg, Qg = trans(int(gaps[j - 1]))
            P = Fg @ P @ Fg.T + Qg
        PH = P @ H
        S = PH @ H + R
        Kj = PH / S
        K[j] = Kj
        P = (eye - np.outer(Kj, H)) @ P
        P = 0.5 * (P + P.T)
        if period and j >= periodic_from + 2 * period and (j - periodic_from) % period == 0:
            a = K[j - period + 1:j + 1]
            b = K[j - 2 * period + 1:j - period + 1]
            if np.abs(a - b).max() <= tol * np.abs(a).max():
                j_conv = j + 1
                break
    if j_conv < U:
        pattern = K[j_conv - period:j_conv]
        reps = -(-(U - j_conv) // period)
        K[j_conv:] = np.tile(pattern, (reps, 1))[:U - j_conv]
    Fs = np.empty((U, dim, dim))
    Fs[0] = np.eye(dim)
    gs, inv = np.unique(gaps, return_inverse=True)
    Fpow = np.stack([trans(int(g))[0] for g in gs])
    Fs[1:] = Fpow[inv]
    IKH = np.eye(dim)[None] - K[:, :, None] * H[None, None, :]
    A = IKH @ Fs
    w = K * d[:, None]
    if j_conv < U and U - j_conv >= 4 * period:
        e_post = np.empty((U, dim))
        e_post[:j_conv] = affine_run(A[:j_conv], w[:j_conv], np.zeros(dim))
        e_post[j_conv:] = _periodic_run(A[j_conv:j_conv + period], w[j_conv:], e_post[j_conv - 1])
    else:
        e_post = affine_run(A, w, np.zeros(dim))
    e_prior = np.empty_like(e_post)
    e_prior[0] = 0.0
    e_prior[1:] = np.einsum("jab,jb->ja", Fs[1:], e_post[:-1])
    return e_prior, e_post


def _periodic_run(A_pat, w, x_init):
    """``x_j = A_{j mod p} x_{j-1} + w_j`` for a periodic ``A`` (pattern of length p).

    Groups p steps into one: within a group ``x_{b,i} = Phi_i x_{b-1} + c_{b,i}``
    (``Phi_i = A_i ... A_0``, ``c`` by a loop over the p positions vectorised
    across groups); the group-to-group recursion is time-invariant (:func:`lti_run`).
    """
    p, dim = A_pat.shape[0], A_pat.shape[1]
    J = w.shape[0]
    B = -(-J // p)
    wp = np.zeros((B * p, dim))
    wp[:J] = w
    wp = wp.reshape(B, p, dim)
    Phi = np.empty((p, dim, dim))
    c = np.empty((B, p, dim))
    Phi[0] = A_pat[0]
    c[:, 0] = wp[:, 0]
    for i in range(1, p):
        Phi[i] = A_pat[i] @ Phi[i - 1]
        c[:, i] = c[:, i - 1] @ A_pat[i].T + wp[:, i]
    E = lti_run(Phi[p - 1], c[:, p - 1], x_init)             # state after each group
    Eprev = np.concatenate([np.asarray(x_init, dtype=float)[None], E[:-1]])
    x = np.einsum("iab,gb->gia", Phi, Eprev) + c
    return x.reshape(B * p, dim)[:J]


def _period(gaps, pmax=64):
    """Period of the tail of ``gaps`` (the last half), or 0 when not periodic."""
    n = gaps.size
    tail = gaps[n // 2:]
    for p in range(1, min(pmax, tail.size // 2) + 1):
        if np.array_equal(tail[p:], tail[:-p]):
            return p
    return 0


def fill_states(e_post: np.ndarray, idx: np.ndarray, n: int, F: np.ndarray, rows=(0, 1)) -> list[np.ndarray]:
    """Error state at every sample: ``e_k = F^(k - idx_j) e+_j`` after the last update ``idx_j <= k``.

    Before the first update the error state is zero. Returns the requested
    components (default: angle and bias), each of shape (n,).
    """
    dim = F.shape[0]
    out = [np.zeros(n) for _ in rows]
    U = idx.size
    if U == 0:
        return out
    start = int(idx[0])
    if U == n or (U == n - start and idx[-1] == n - 1):
        for o, c in zip(out, rows):
            o[start:] = e_post[:, c]
        return out
    counts = np.diff(np.append(idx, n))
    r = np.arange(start, n) - np.repeat(idx, counts)
    Fr = matrix_powers(F, int(counts.max()))
    e_rep = [np.repeat(e_post[:, m], counts) for m in range(dim)]
    for o, c in zip(out, rows):
        acc = o[start:]
        for m in range(dim):
            coef = Fr[:, c, m]
            if not np.any(coef):
                continue
            if np.all(coef == 1.0):
                acc += e_rep[m]
            else:
                acc += coef[r] * e_rep[m]
    return out
