"""The exact Kalman filter at update instants whose gaps follow no pattern (no loop over updates).

A *step* is the prediction over gap ``g_j`` followed by the measurement update of
update ``j`` (update 0 is fused directly from ``P_first``).  The steps are cut into
level-1 blocks of ``b1 ~ U^(1/3)`` steps, grouped ``b2 ~ sqrt(#blocks)`` at a time into
level-2 blocks.  Every run of steps has an associative *element*
``(A, b, C, eta, J)`` (Särkkä & García-Fernández, *Temporal parallelization of Bayesian
smoothers*, IEEE TAC 2021): given the run's starting state ``x``, the final posterior
is ``N(A x + b, C)`` and the run's measurements carry the information ``(eta, J)``
about ``x``.  From the posterior ``(P, e)`` before a run, the one after it is

``P <- A (I + P J)^-1 P A^T + C``,   ``e <- A (I + P J)^-1 (e + P eta) + b``

(:func:`_apply`), and two runs compose by :func:`_compose`.  The passes, each a loop
vectorised across blocks:

1. level-1 elements, by appending one step at a time; a step's ``J`` has rank 1, so
   this is a Sherman-Morrison update with one scalar division (:func:`_append_step`);
2. level-2 elements, composing the level-1 ones (batched 4x4-at-most solves);
3. posterior at every level-2 block start (a loop over ~sqrt(U^(2/3)) blocks), then at
   every level-1 block start (applying the level-1 elements, vectorised across level-2
   blocks);
4. the plain KF -- the twin's formulas ``P- = F^g P F^gT + Q_g``, ``K = P- H^T / S``,
   ``P = P- - K S K^T``, ``e+ = F^g e + K (d - H F^g e)`` -- inside every level-1 block
   from its start (:func:`_filter_pass`).

Nothing is approximated: the elements are exact identities of the linear-Gaussian
model, every quantity is a covariance, an information matrix or a contraction (no
matrix is inverted but the well-conditioned ``I + P J``, eigenvalues >= 1, by LAPACK),
and each level-1 block re-runs the exact recursion, which contracts rounding
differences.  Against a per-update loop the states agree to ~1e-15.  Work: O(U dim^3)
flops with ~4 U^(1/3) vectorised iterations.
"""

from __future__ import annotations

import math

import numpy as np

from tiltlog.filters._linear import discrete_noise_sum

__all__ = ["irregular_updates"]

#: Steps per level-1 block: about (#steps)^(1/3), at least this.
_BLOCK_MIN = 16


def irregular_updates(d: np.ndarray, F: np.ndarray, Q: np.ndarray, H: np.ndarray, R: float,
                      P_first: np.ndarray, gaps: np.ndarray, block: int | None = None) -> np.ndarray:
    """Posterior error states ``e+_j`` of the exact KF at updates with arbitrary gaps.

    Parameters
    ----------
    d : numpy.ndarray
        Measurement deviations at the updates, shape (U,).
    F, Q : numpy.ndarray
        One-sample transition and process noise, shape (dim, dim).
    H : numpy.ndarray
        Measurement row, shape (dim,).
    R : float
        Measurement variance.
    P_first : numpy.ndarray
        Prior covariance at update 0, shape (dim, dim).
    gaps : numpy.ndarray
        ``idx_j - idx_{j-1}``, shape (U-1,), integers >= 1.
    block : int or None
        Steps per level-1 block (default about ``U^(1/3)``); any value gives the same result.

    Returns
    -------
    numpy.ndarray
        ``e+_j``, shape (U, dim).
    """
    d = np.asarray(d, dtype=float)
    F, Q, H = (np.asarray(a, dtype=float) for a in (F, Q, H))
    U, dim = d.shape[0], F.shape[0]
    e_post = np.empty((U, dim))
    if U == 0:
        return e_post
    PH = P_first @ H
    S = float(H @ PH) + R
    K0 = PH / S
    P0 = P_first - np.outer(K0, K0) * S
    P0 = 0.5 * (P0 + P0.T)
    e_post[0] = K0 * d[0]
    n = U - 1
    if n == 0:
        return e_post
    b1 = block if block else max(_BLOCK_MIN, round(n ** (1 / 3)))
    b1 = min(max(int(b1), 1), n)
    nb1 = -(-n // b1)
    b2 = max(1, math.isqrt(nb1 - 1) + 1)
    nb2 = -(-nb1 // b2)
    steps = _StepTable(F, Q, H, R, np.asarray(gaps, dtype=np.int64), nb1 * b1)
    if nb1 * b1 > n:                # padding repeats the previous block's gaps (its values are never used)
        steps.index[n:] = steps.index[n - b1:nb1 * b1 - b1]
    gi = _columns(steps.index.reshape(nb1, b1))
    dd = np.zeros(nb1 * b1)
    dd[:n] = d[1:]
    dd = dd.reshape(nb1, b1)
    # 1., 2. elements of the level-1 blocks, then of the level-2 blocks (b2 level-1 blocks each)
    E1 = _stacked(_block_elements(steps, gi, dd), nb2 * b2)
    E1 = [x.reshape((nb2, b2) + x.shape[1:]) for x in E1]
    E2 = _identity(dim, nb2)
    for j in range(b2):
        E2 = _compose(E2, [x[:, j] for x in E1])
    # 3. covariance and error state at every level-2 block start, then at every level-1 block start
    P2 = np.empty((nb2, dim, dim))
    e2 = np.empty((nb2, dim))
    P2[0], e2[0] = P0, e_post[0]
    for m in range(nb2 - 1):
        P2[m + 1:m + 2], e2[m + 1:m + 2] = _apply(P2[m:m + 1], e2[m:m + 1], [x[m:m + 1] for x in E2])
    P1 = np.empty((nb2, b2, dim, dim))
    e1 = np.empty((nb2, b2, dim))
    P, e = P2, e2
    for j in range(b2):
        P1[:, j], e1[:, j] = P, e
        if j + 1 < b2:
            P, e = _apply(P, e, [x[:, j] for x in E1])
    P1 = np.ascontiguousarray(np.moveaxis(P1.reshape(nb2 * b2, dim, dim)[:nb1], 0, -1))
    e1 = np.ascontiguousarray(e1.reshape(nb2 * b2, dim)[:nb1].T)
    # 4. the plain filter inside every level-1 block from its start
    out = _filter_pass(steps, gi, dd, P1, e1, R)             # (b1, dim, nb1)
    e_post[1:] = out.transpose(2, 0, 1).reshape(nb1 * b1, dim)[:n]
    return e_post


# Elements ``(A, b, C, eta, J)`` of runs of steps, stacked (n, dim, dim) / (n, dim): ``A`` maps the
# run's starting state to its final posterior mean, ``b`` is the mean's data part, ``C`` the final
# posterior covariance, ``J`` and ``eta`` the information the run's measurements give about the
# starting state -- all given that state.

def _identity(dim, n):
    return [np.repeat(np.eye(dim)[None], n, axis=0), np.zeros((n, dim)), np.zeros((n, dim, dim)),
            np.zeros((n, dim)), np.zeros((n, dim, dim))]


def _stacked(el, size):
    """Component-first elements -> stacked, padded with identity elements to ``size``."""
    n, dim = el[0].shape[-1], el[0].shape[0]
    out = _identity(dim, size)
    for o, x in zip(out, el):
        o[:n] = np.moveaxis(x, -1, 0)
    return out


def _tr(X):
    return X.transpose(0, 2, 1)


def _compose(ei, ej):
    """Element of run i followed by run j (batched): with ``M = I + C_i J_j`` and ``v = eta_j - J_j b_i``,

    ``A = A_j M^-1 A_i``, ``b = A_j M^-1 (b_i + C_i eta_j) + b_j``, ``C = A_j M^-1 C_i A_j^T + C_j``,
    ``eta = A_i^T (v - J_j M^-1 C_i v) + eta_i``, ``J = A_i^T J_j M^-1 A_i + J_i``
    (``(I + J C)^-1 = I - J M^-1 C`` and ``(I + J C)^-1 J = J M^-1``).
    """
    Ai, bi, Ci, hi, Ji = ei
    Aj, bj, Cj, hj, Jj = ej
    dim = Ai.shape[1]
    M = Ci @ Jj
    M[:, range(dim), range(dim)] += 1.0
    v = hj - (Jj @ bi[:, :, None])[:, :, 0]
    rhs = np.concatenate([Ai, (bi + (Ci @ hj[:, :, None])[:, :, 0])[:, :, None], Ci,
                          Ci @ v[:, :, None]], axis=2)
    X = np.linalg.solve(M, rhs)
    XA, Xb, XC, Xv = X[:, :, :dim], X[:, :, dim], X[:, :, dim + 1:2 * dim + 1], X[:, :, 2 * dim + 1:]
    A = Aj @ XA
    b = (Aj @ Xb[:, :, None])[:, :, 0] + bj
    C = Aj @ XC @ _tr(Aj) + Cj
    eta = (_tr(Ai) @ (v[:, :, None] - Jj @ Xv))[:, :, 0] + hi
    J = _tr(Ai) @ Jj @ XA + Ji
    return [A, b, 0.5 * (C + _tr(C)), eta, 0.5 * (J + _tr(J))]


def _apply(P, e, el):
    """Posterior ``(P, e)`` after a run, from the posterior before it (batched):
    ``M = I + P J``, ``P <- A M^-1 P A^T + C``, ``e <- A M^-1 (e + P eta) + b``."""
    A, b, C, eta, J = el
    dim = P.shape[1]
    M = P @ J
    M[:, range(dim), range(dim)] += 1.0
    rhs = np.concatenate([P, (e + (P @ eta[:, :, None])[:, :, 0])[:, :, None]], axis=2)
    X = np.linalg.solve(M, rhs)
    XP = 0.5 * (X[:, :, :dim] + _tr(X[:, :, :dim]))             # = (P^-1 + J)^-1, symmetric
    Pn = A @ XP @ _tr(A) + C
    en = (A @ X[:, :, dim:])[:, :, 0] + b
    return 0.5 * (Pn + _tr(Pn)), en


# Batches of small matrices are stored component-first, (dim, dim, n) and vectors (dim, n): numpy's
# matmul on (n, dim, dim) stacks costs ~130 ns per product, these broadcasts 10-50.

def _mm(A, B):
    """Batched ``A @ B`` for (dim, dim, n) stacks."""
    return np.einsum("ikn,kjn->ijn", A, B)


def _mmT(A, B):
    """Batched ``A @ B^T`` for (dim, dim, n) stacks."""
    return np.einsum("ikn,jkn->ijn", A, B)


def _mv(A, x):
    """Batched ``A @ x`` for a (dim, dim, n) stack and (dim, n) vectors."""
    return np.einsum("ikn,kn->in", A, x)


def _sym(P):
    return 0.5 * (P + P.transpose(1, 0, 2))


class _StepTable:
    """Per distinct gap: ``F^g``, ``Q_g`` and the one-step associative element; ``index`` maps steps to them.

    Tables are (dim, dim, G) / (dim, G).  ``index`` has ``size`` entries (padding after
    the real steps points at entry 0; padded steps only occur in the last block, whose
    end is never used).
    """

    def __init__(self, F, Q, H, R, gaps, size):
        dim = F.shape[0]
        gs, inv = np.unique(gaps, return_inverse=True)
        if gs.size and gs[0] < 1:
            raise ValueError(f"update gaps must be >= 1, got {int(gs[0])}")
        self.index = np.zeros(size, dtype=np.intp)
        self.index[:gaps.size] = inv
        G = max(gs.size, 1)
        Fg = np.empty((G, dim, dim))
        Qg = np.empty((G, dim, dim))
        Fp, Qs, g_prev = np.eye(dim), np.zeros((dim, dim)), 0
        for i, g in enumerate(gs.tolist() or [1]):     # increasing gaps: extend the previous power
            Qs = _advance_noise(F, Q, Fp, Qs, g - g_prev)
            Fp = np.linalg.matrix_power(F, g - g_prev) @ Fp
            g_prev = g
            Fg[i], Qg[i] = Fp, Qs
        QH = Qg @ H                                                   # (G, dim)
        S0 = QH @ H + R
        k0 = QH / S0[:, None]
        A1 = Fg - k0[:, :, None] * (H @ Fg)[:, None, :]
        C1 = Qg - k0[:, :, None] * k0[:, None, :] * S0[:, None, None]
        C1 = 0.5 * (C1 + C1.transpose(0, 2, 1))
        f = np.einsum("gji,j->gi", Fg, H)                             # F^gT H^T

        def comp(a):
            return np.ascontiguousarray(np.moveaxis(a, 0, -1))

        self.Fg, self.Qg, self.A1, self.C1 = comp(Fg), comp(Qg), comp(A1), comp(C1)
        self.f, self.S0, self.k0 = comp(f), S0, comp(k0)
        self.H = H
        self.Hc = H[:, None]                                          # broadcasts over (dim, n)


    def take(self, name, g):
        """Table ``name`` at entries ``g``, contiguous (dim, dim, n) or (dim, n); for a slice (one entry
        for the whole column, see :func:`_columns`) a (dim, dim, 1) or (dim, 1) view that broadcasts."""
        tab = getattr(self, name)
        if isinstance(g, slice):
            return tab[..., g]
        return np.take(tab, g, axis=-1)


def _advance_noise(F, Q, Fp, Qs, k):
    """Noise sum over ``g + k`` steps from the one over ``g`` (``Qs``, with ``Fp = F^g``)."""
    if k == 0:
        return Qs
    Fk = np.linalg.matrix_power(F, k)
    out = Fk @ Qs @ Fk.T + discrete_noise_sum(F, Q, k)
    return 0.5 * (out + out.T)


def _columns(gi):
    """Per step of the blocks, the step-table entries: a one-entry slice when every block has the same
    gap there (a constant or periodic pattern: no gather, the table entry broadcasts), else the column."""
    same = (gi == gi[:1]).all(axis=0)
    return [slice(int(gi[0, r]), int(gi[0, r]) + 1) if same[r] else gi[:, r] for r in range(gi.shape[1])]


def _block_elements(steps, gi, dd):
    """Associative elements ``(A, b, C, eta, J)`` of the blocks, shapes (dim, dim, nb) / (dim, nb).

    Built by appending the blocks' steps one at a time (:func:`_append_step`), vectorised
    across blocks, from the identity element ``(I, 0, 0, 0, 0)``.
    """
    nb, nstep = dd.shape
    dim = steps.H.shape[0]
    el = (np.repeat(np.eye(dim)[:, :, None], nb, axis=2), np.zeros((dim, nb)), np.zeros((dim, dim, nb)),
          np.zeros((dim, nb)), np.zeros((dim, dim, nb)))
    for r in range(nstep):
        el = _append_step(*el, steps, gi[r], dd[:, r])
    return el


def _append_step(A, b, C, eta, J, steps, g, y):
    """Compose the run elements with one step each (entries ``g`` of the step table, measurements ``y``).

    The step's element is ``A1 = (I - k0 H) F^g``, ``b1 = k0 y``, ``C1``, ``eta1 = f y / S0``,
    ``J1 = f f^T / S0``.  With ``c = C f``, ``s = S0 + f^T c``, ``a = A^T f`` and
    ``nu = y - f^T b``: ``(I + C J1)^-1 = I - c f^T / s``, and the composition is

    ``A <- A1 (A - c a^T / s)``, ``b <- A1 (b + c nu / s) + k0 y``,
    ``C <- A1 (C - c c^T / s) A1^T + C1``, ``eta <- eta + a nu / s``, ``J <- J + a a^T / s``.
    """
    f, A1, k0 = steps.take("f", g), steps.take("A1", g), steps.take("k0", g)
    c = _mv(C, f)
    s = steps.S0[g] + (f * c).sum(axis=0)
    fa = (A * f[:, None, :]).sum(axis=0)                            # A^T f
    cs = c / s
    nu_s = (y - (f * b).sum(axis=0)) / s
    fas = fa / s
    J = J + fa[:, None, :] * fas[None, :, :]
    eta = eta + fa * nu_s
    b = _mv(A1, b + c * nu_s) + k0 * y
    A = _mm(A1, A - cs[:, None, :] * fa[None, :, :])
    Cp = C - cs[:, None, :] * c[None, :, :]
    C = _sym(_mmT(_mm(A1, Cp), A1) + steps.take("C1", g))
    return A, b, C, eta, J


def _filter_pass(steps, gi, dd, P_start, e_start, R):
    """The plain KF (the twin's formulas) inside every block from its start; ``e+`` of shape (b, dim, nb)."""
    nb, nstep = dd.shape
    dim = P_start.shape[0]
    Hc = steps.Hc
    out = np.empty((nstep, dim, nb))
    P, e = P_start, e_start
    for r in range(nstep):
        g = gi[r]
        Fg = steps.take("Fg", g)
        P = _mmT(_mm(Fg, P), Fg) + steps.take("Qg", g)
        e = _mv(Fg, e)
        PH = (P * Hc[None]).sum(axis=1)
        S = (PH * Hc).sum(axis=0) + R
        K = PH / S
        P = _sym(P - K[:, None, :] * PH[None, :, :])
        e += K * (dd[:, r] - (Hc * e).sum(axis=0))
        out[r] = e
    return out
