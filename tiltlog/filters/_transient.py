"""Closed-form start-up transient of a KF around a (periodic) steady-state reference filter.

The exact filter started from ``P_first`` is the reference filter (priors ``Pb_j``) plus a
correction that is valid for any time-varying reference:

``e-_j = e-ss_j + Phi_j X_j z_j``,  ``P_j = Pb_j + Phi_j X_j Phi_j^T``,
``X_j = D0 (I + O_j D0)^-1``,  ``z_j = sum_{i<j} h_i^T nu_i / S_i``,
``O_j = sum_{i<j} h_i^T h_i / S_i``,  ``h_i = H Phi_i``,

with ``Phi_j = Ab_{j-1} .. Ab_0`` the reference filter's prior-to-prior closed loop
(``Ab_r = F^{g_r} (I - Kb_r H)``), ``D0 = P_first - Pb_0`` and ``nu`` the reference
filter's innovations: the exact KF is the reference one plus the Bayesian estimate of
the initial-state part of its error, revealed by its innovations through ``h``.  The
correction is evaluated while ``Phi_j`` is not negligible (entries above 1e-15; the
dropped remainder is checked to be below 1e-12 deg, else the window grows).
"""

from __future__ import annotations

import math

import numpy as np

from tiltlog.filters._linear import matrix_powers, skinny_matmul

__all__ = ["transient", "transient_length", "solve_small", "free_response", "GainSwitch", "DROP_TOL"]

#: The transient correction is evaluated while some entry of Phi_j is above this.
_TRANSIENT_TOL = 1e-15
#: ... and the remainder dropped after it must be below this (deg, or the state's unit).
DROP_TOL = 1e-12


#: Updates per chunk of the transient correction (bounds its memory).
_CHUNK = 1 << 15


def transient(d, ref, D0, Psi, e_post_ss, e_init, H, R, C, Jb, Jc, switch=None):
    """Closed-form start-up correction on the first ``Jc`` updates (see the module docstring).

    Returns ``(out, bound, stop, delta)``: ``C e+_j`` of the exact filter on updates ``[0, stop)``
    and a bound on the part dropped after ``Jc``.  With ``switch`` (a :class:`GainSwitch`), the
    evaluation stops early at the end of the first chunk after which the gains equal the
    reference ones to within ``switch``'s proven bound: then ``stop < Jc`` and ``delta`` is the
    prior error-state correction at update ``stop`` (it only propagates from there, see
    :func:`free_response`); else ``stop = Jc`` and ``delta`` is None.
    """
    dim, p = D0.shape[0], len(Psi) - 1
    Sb, PbH, Fg = ref["S"], ref["P"] @ H, ref["Fg"]
    Hnz = [(a, float(H[a])) for a in range(dim) if H[a] != 0.0]
    # reference priors e-_i = Fg[phase(i-1)] e+_{i-1}
    e_pr = np.empty((Jc, dim))
    e_pr[0] = e_init
    for r in range(p):
        e_pr[r + 1::p] = e_post_ss[r:Jc - 1:p] @ Fg[r].T
    nu = d - e_pr @ H
    Phi_per = Psi[p]
    Lb = min(Jb, max(1, _CHUNK // p), max(16, -(-Jb // 8)))
    base = matrix_powers(Phi_per, Lb)                    # Phi_per^m, m < Lb
    Psi_s = np.stack(Psi[:p])                            # (p, dim, dim)
    O_c = np.zeros((dim, dim))
    z_c = np.zeros(dim)
    out = np.empty((C.shape[0], Jc))
    shift = np.eye(dim)                                  # Phi_per^(first block of the chunk)
    Xz_last = np.zeros(dim)
    for b0 in range(0, Jb, Lb):
        nb = min(Lb, Jb - b0)
        i0, i1 = b0 * p, min((b0 + nb) * p, Jc)
        L = i1 - i0
        pw = (base[:nb].reshape(nb * dim, dim) @ shift).reshape(nb, dim, dim)
        if p == 1:
            Phi = pw
        else:                                            # Phi_{m p + r} = Psi_r Phi_per^m
            Phi = np.einsum("rab,mbc->mrac", Psi_s, pw).reshape(nb * p, dim, dim)
        Phi = Phi[:L]
        h = Hnz[0][1] * Phi[:, Hnz[0][0], :]             # (L, dim): H Phi_i
        for a, w in Hnz[1:]:
            h = h + w * Phi[:, a, :]
        ph = np.arange(i0, i1) % p
        hw = h / Sb[ph][:, None]
        Ob = np.empty((L, dim, dim))
        Ob[0] = O_c
        if L > 1:
            np.cumsum(hw[:-1, :, None] * h[:-1, None, :], axis=0, out=Ob[1:])
            Ob[1:] += O_c
        O_c = Ob[-1] + np.outer(hw[-1], h[-1])
        z = np.empty((L, dim))
        z[0] = z_c
        if L > 1:
            np.cumsum(hw[:-1] * nu[i0:i1 - 1, None], axis=0, out=z[1:])
            z[1:] += z_c
        z_c = z[-1] + hw[-1] * nu[i1 - 1]
        M = (Ob.reshape(L * dim, dim) @ D0).reshape(L, dim, dim)
        M[:, range(dim), range(dim)] += 1.0              # I + O_i D0
        rhs = np.stack([z, h], axis=2)                   # (L, dim, 2)
        sol = solve_small(M, rhs)
        Xv = (sol.transpose(0, 2, 1).reshape(L * 2, dim) @ D0.T).reshape(L, 2, dim)   # D0 sol
        Xz_last = Xv[-1, 0]
        corr = Phi[:, :, 0] * Xv[:, 0, 0][:, None]
        phc = Phi[:, :, 0] * Xv[:, 1, 0][:, None]
        for b in range(1, dim):
            corr += Phi[:, :, b] * Xv[:, 0, b][:, None]
            phc += Phi[:, :, b] * Xv[:, 1, b][:, None]
        ep = e_pr[i0:i1] + corr
        PH = PbH[ph] + phc
        K = PH / (PH @ H + R)[:, None]
        inn = d[i0:i1] - ep @ H
        ep += K * inn[:, None]
        out[:, i0:i1] = C @ ep.T
        shift = shift @ np.linalg.matrix_power(Phi_per, nb)
        if switch is not None and i1 < Jc and i1 % p == 0:
            XJ = D0 @ np.linalg.inv(np.eye(dim) + O_c @ D0)           # X at update i1
            XJ = 0.5 * (XJ + XJ.T)
            delta = shift @ (XJ @ z_c)                                # Phi_J X_J z_J
            if switch.bound(shift, XJ, delta) < DROP_TOL:
                return out[:, :i1], 0.0, i1, delta
    # Dropped after Jc: the state correction Phi_i X_i z_i (and its effect (I - K H) on e+, a
    # factor <= 2), with ||Phi_i|| <= ||Phi_per^Jb|| (decaying) and X_i z_i converged; the
    # gain correction Phi_i X_i h_i^T is second order in Phi_i.
    bound = 2.0 * np.abs(C).sum(axis=1).max() * dim * np.abs(shift).max() * np.abs(Xz_last).max()
    return out, bound, Jc, None


class GainSwitch:
    """When the exact filter's gains have converged to the reference (periodic steady) ones.

    After update ``J`` (a period boundary) the exact filter is the reference filter plus a
    prior correction ``delta_J`` that only propagates (``free_response``), up to the effect of
    the remaining gain differences ``dK_i = K_i - Kb_i``.  That effect on the posterior state is
    ``eps_j = A+_j eps_{j-1} + dK_j nu_j`` (``A+`` the reference's posterior closed loop, ``nu``
    the exact innovations), so for every later update

    ``|C eps_j| <= ||C|| G+ nu_max sum_{i>=J} ||dK_i||``

    with (2-norms) ``G+ >= ||A+_j .. A+_i||`` for every span, ``P_i - Pb_i = Phi_i X_i Phi_i^T``,
    ``X_i = X_J (I + (O_i - O_J) X_J)^-1`` so ``||X_i|| <= ||X_J|| / (1 - o)`` with
    ``o >= ||O_i - O_J|| ||X_J||`` (``||O_i - O_J|| <= ||H||^2 sum ||Phi_l||^2 / min Sb``; no sign
    condition on ``D0 = P_first - Pb_0``),
    ``||Phi_i|| <= ||Psi_r|| kappa rho^m ||Phi_J||`` (``Phi_per = V diag(lambda) V^-1``,
    ``kappa = cond(V)``, ``rho`` its spectral radius), and
    ``||dK_i|| <= ||(P_i - Pb_i) H^T|| (1 + ||Pb_i H^T|| ||H|| / Sb_i) / R``.
    ``nu_max`` bounds ``|d_i| + ||H|| ||e-_i||`` from the reference filter's own bound
    (``kappa+ / (1 - rho+)`` times the largest drive) plus the correction.  Not available
    (``None`` from :meth:`build`) when ``Phi_per`` is not safely diagonalisable (the full
    closed-form window is then used).
    """

    def __init__(self, tail, nu_fixed, nu_per_delta, obs):
        self._tail, self._nu0, self._nud, self._obs = tail, nu_fixed, nu_per_delta, obs

    @classmethod
    def build(cls, d, ref, D0, Psi, Ap, e_init, H, R, C):
        """The constants of the bound; None when it does not apply.

        ``Psi`` are the prior closed-loop products over one period (``Psi[p] = Phi_per``),
        ``Ap`` the reference's posterior closed loops ``(I - Kb_r H) F^g`` of the p phases.
        """
        dim, p = D0.shape[0], len(Psi) - 1
        heads, tails = [np.eye(dim)], [np.eye(dim)]
        for r in range(p):
            heads.append(Ap[r] @ heads[-1])
            tails.append(tails[-1] @ Ap[p - 1 - r])
        kap, rho = _modal(Psi[p])
        kap_p, rho_p = _modal(heads[p])
        if kap is None or kap_p is None:
            return None
        n2 = np.linalg.norm
        psi2 = sum(n2(Psi[r], 2) ** 2 for r in range(p))
        hn = n2(H)
        PbH = ref["P"] @ H
        cK = max((1.0 + n2(PbH[r]) * hn / ref["S"][r]) / R for r in range(p))
        # any span of posterior steps: inside one period (at most p - 1 steps), or a period's tail,
        # whole periods (kappa+ rho+^m <= kappa+) and a period's head
        inside = max(1.0, max(n2(a, 2) for a in Ap)) ** (p - 1)
        G = max(inside, max(n2(t, 2) for t in tails) * kap_p * max(n2(h, 2) for h in heads))
        tail = n2(C, 2) * G * cK * hn * psi2 * kap ** 2 / (1.0 - rho ** 2)
        Kmax = max(n2(k) for k in ref["K"])
        Fmax = max(n2(f, 2) for f in ref["Fg"])
        x0 = n2(np.linalg.solve(ref["Fg"][p - 1], e_init)) if np.any(e_init) else 0.0
        e_ss = Fmax * G * (x0 + Kmax * np.abs(d).max() * p / (1.0 - rho_p))
        nu_fixed = np.abs(d).max() + hn * (e_ss + 1.0)         # + 1: the dropped part itself, far below
        nu_per_delta = hn * kap * max(n2(Psi[r], 2) for r in range(p + 1))
        obs = hn ** 2 * psi2 * kap ** 2 / ((1.0 - rho ** 2) * float(np.min(ref["S"])))
        return cls(tail, nu_fixed, nu_per_delta, obs)

    def bound(self, Phi_J, X_J, delta_J) -> float:
        """The bound on ``|C eps|`` if the exact evaluation stopped at ``J`` (inf when none is proven)."""
        phi2 = np.linalg.norm(Phi_J, 2) ** 2
        x = np.linalg.norm(X_J, 2)
        o = self._obs * x * phi2             # ||(O_i - O_J) X_J|| for every later i
        if not o < 0.5:
            return math.inf
        nu = self._nu0 + self._nud * np.linalg.norm(delta_J)
        return float(self._tail * nu * x / (1.0 - o) * phi2)


def _modal(A):
    """``(cond(V), spectral radius)`` of ``A = V diag(lambda) V^-1``; ``(None, None)`` when that is unsafe."""
    w, V = np.linalg.eig(A)
    rho = float(np.abs(w).max())
    if not rho < 1.0:
        return None, None
    kap = float(np.linalg.cond(V))
    if not np.isfinite(kap) or kap > 1e8:
        return None, None
    return kap, rho


def free_response(Phi_per, delta, W, nblocks):
    """``W_r Phi_per^m delta`` for blocks ``m < M`` and phases ``r``, shape (k, M p).

    ``W`` (p, k, dim) maps the prior correction at phase 0 of a block to the outputs at each
    phase.  ``M <= nblocks``: it stops once ``Phi_per^m`` is negligible (:func:`transient_length`);
    the response after it (zero) is not formed.
    """
    p, k, dim = W.shape
    M = transient_length(Phi_per, nblocks)
    V = np.empty((M, dim))
    V[0] = delta
    filled, At = 1, np.array(Phi_per, dtype=float).T
    while filled < M:
        m = min(filled, M - filled)
        V[filled:filled + m] = _rows_at(V[:m], At)
        filled += m
        At = At @ At
    if p == 1:
        return skinny_matmul(W[0], V.T)
    out = np.empty((k, M, p))
    for r in range(p):
        out[:, :, r] = skinny_matmul(W[r], V.T)
    return out.reshape(k, M * p)


def _rows_at(V, A):
    """``V @ A`` for long ``V`` (m, dim) and a small ``A`` (dim, dim), without BLAS (see skinny_matmul)."""
    out = V[:, :1] * A[0]
    for j in range(1, A.shape[0]):
        out += V[:, j:j + 1] * A[j]
    return out


def solve_small(M, rhs):
    """Batched solve of tiny systems ``M_i x_i = rhs_i``; explicit for 2x2, Gaussian elimination otherwise.

    The elimination runs without pivoting on component arrays; rows whose residual is not
    at rounding level are re-solved by LAPACK.
    """
    dim = M.shape[1]
    if dim == 1:
        return rhs / M[:, :1, :1]
    if dim == 2:
        a, b, c, e = M[:, 0, 0], M[:, 0, 1], M[:, 1, 0], M[:, 1, 1]
        det = a * e - b * c
        r0, r1 = rhs[:, 0], rhs[:, 1]
        out = np.empty_like(rhs)
        out[:, 0] = (e[:, None] * r0 - b[:, None] * r1) / det[:, None]
        out[:, 1] = (a[:, None] * r1 - c[:, None] * r0) / det[:, None]
        return out
    A = [[M[:, i, j].copy() for j in range(dim)] for i in range(dim)]
    x = [rhs[:, i, :].copy() for i in range(dim)]
    for k in range(dim):
        inv = 1.0 / A[k][k]
        for i in range(k + 1, dim):
            f = A[i][k] * inv
            for j in range(k + 1, dim):
                A[i][j] -= f * A[k][j]
            x[i] -= f[:, None] * x[k]
    for k in range(dim - 1, -1, -1):
        for j in range(k + 1, dim):
            x[k] -= A[k][j][:, None] * x[j]
        x[k] /= A[k][k][:, None]
    out = np.stack(x, axis=1)
    # componentwise backward error (Oettli-Prager): |M x - rhs| <= tol (|M| |x| + |rhs|)
    ax = [np.abs(v) for v in x]
    bad = np.zeros(rhs.shape[:1] + rhs.shape[2:], dtype=bool)
    for i in range(dim):
        r = -rhs[:, i, :]
        scale = np.abs(rhs[:, i, :])
        for j in range(dim):
            mij = M[:, i, j, None]
            r += mij * x[j]
            scale += np.abs(mij) * ax[j]
        bad |= np.abs(r) > 1e-13 * scale
    bad = np.flatnonzero(bad.any(axis=1))
    if bad.size:
        out[bad] = np.linalg.solve(M[bad], rhs[bad])
    return out


def transient_length(Ab, U):
    """Smallest j (capped at U) with every entry of Ab^i below the tolerance for i >= j.

    Found by repeated squaring and a binary search over exponents (a few small products).
    """
    def small(A):
        return np.abs(A).max() < _TRANSIENT_TOL

    squares = [np.array(Ab, dtype=float)]
    while not small(squares[-1]):
        if 2 ** (len(squares) - 1) >= U:
            return U
        squares.append(squares[-1] @ squares[-1])
    j, A = 0, np.eye(Ab.shape[0])
    for m in range(len(squares) - 2, -1, -1):
        cand = A @ squares[m]
        if not small(cand):
            j, A = j + 2 ** m, cand
    return min(j + 1 + 8, U)       # a few extra steps against non-monotone decay
