"""The shared Kalman engine: a linear KF evaluated only at its update instants.

Every Kalman-type filter here (kf, horizon, model, mkf, paper) is written in
*error-state* form around the open-loop prediction ``x_ol`` (the model run from the
initial state with the gyro and no measurement):  ``x_hat = x_ol + e``.  Between
updates ``e`` only propagates (``e_k = F e_{k-1}``: the gyro is already in
``x_ol``); at update ``j`` (sample ``idx_j``) it is corrected with the deviation
``d_j = y_j - H x_ol``.  So the data enter only through ``d`` and the whole filter
is a linear recursion at the update instants:

``e-_j = F^g_j e+_{j-1}``,   ``e+_j = e-_j + K_j (d_j - H e-_j)``.

**Repeating gaps** (constant spacing, or a periodic pattern such as a 75 Hz tilt held
on a 1 kHz log: gaps 13, 13, 14) are solved exactly without a loop over updates:

* the *periodic steady-state* filter (prior covariances ``Pb_r`` at the ``p`` phases
  of the pattern, the stabilising solution of the lifted DARE, see
  :func:`periodic_reference`) is run as a block-LTI recursion over periods, by a
  Schur decomposition and first-order :func:`scipy.signal.lfilter` sections
  (:func:`_steady_outputs`); only the requested output rows are formed;
* the start-up transient (``P_first != Pb_0``) is added as the exact closed-form
  correction (valid for any time-varying reference, here the periodic one)

  ``e-_j = e-ss_j + Phi_j X_j z_j``,  ``P_j = Pb_j + Phi_j X_j Phi_j^T``,
  ``X_j = D0 (I + O_j D0)^-1``,  ``z_j = sum_{i<j} h_i^T nu_i / S_i``,
  ``O_j = sum_{i<j} h_i^T h_i / S_i``,  ``h_i = H Phi_i``,

  with ``Phi_j = Ab_{j-1} .. Ab_0`` the reference filter's prior-to-prior closed loop
  (``Ab_r = F^{g_r} (I - Kb_r H)``), ``D0 = P_first - Pb_0`` and ``nu`` the reference
  filter's innovations: the exact KF is the reference one plus the Bayesian estimate of
  the initial-state part of its error, revealed by its innovations through ``h``.  The
  correction is evaluated while ``Phi_j`` is not negligible (entries above 1e-15; the
  dropped remainder is checked to be below 1e-12 deg, else the window grows).

A few irregular leading gaps are handled by an exact loop before the periodic part;
a log whose gaps never repeat falls back to an exact gain loop over all updates and a
log-depth scan for the states (:func:`_irregular`).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from scipy.signal import lfilter

from tiltlog.filters._linear import affine_run, discrete_noise_sum, lti_run, matrix_powers, riccati_step, steady_state

__all__ = ["kalman_updates", "fill_states", "fill_linear", "angle_bias_block", "prior_at", "periodic_reference"]

#: The transient correction is evaluated while some entry of Phi_j is above this.
_TRANSIENT_TOL = 1e-15
#: ... and the remainder dropped after it must be below this (deg, or the state's unit).
_DROP_TOL = 1e-12
#: Longest irregular prefix handled by an exact loop before the periodic fast path.
_PREFIX_MAX = 2048


def prior_at(F: np.ndarray, Q: np.ndarray, P0: np.ndarray, k: int) -> np.ndarray:
    """Covariance after ``k`` prediction steps from ``P0`` (no measurement)."""
    Fk = np.linalg.matrix_power(F, k)
    return Fk @ P0 @ Fk.T + discrete_noise_sum(F, Q, k)


def kalman_updates(d: np.ndarray, F: np.ndarray, Q: np.ndarray, H: np.ndarray, R: float,
                   P_first: np.ndarray, gaps: np.ndarray, C: np.ndarray) -> np.ndarray:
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
    gaps : numpy.ndarray
        ``idx_j - idx_{j-1}`` for ``j = 1..U-1``, shape (U-1,), integers >= 1.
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
    gaps = np.asarray(gaps, dtype=np.int64)
    pat, j0 = _repeating_tail(gaps) if gaps.size else (np.array([1]), 0)
    if pat is None or j0 > _PREFIX_MAX or U - j0 < 2 * pat.size:
        return C @ _irregular(d, F, Q, H, R, P_first, gaps)[1].T
    out = np.empty((C.shape[0], U))
    P, e_init = P_first, np.zeros(dim)
    if j0:
        e_pre, P, e_init = _exact_loop(d[:j0], F, Q, H, R, P_first, gaps[:j0])
        out[:, :j0] = C @ e_pre.T
    out[:, j0:] = _periodic(d[j0:], F, Q, H, R, P, e_init, pat, C)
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


def periodic_reference(F: np.ndarray, Q: np.ndarray, H: np.ndarray, R: float, pat: np.ndarray) -> dict:
    """Periodic steady state of a KF whose update gaps repeat ``pat`` (length p).

    Phase ``r`` is an update followed by a gap of ``pat[r]`` samples.  The prior
    covariance at phase 0 is the stabilising solution of the DARE of the *lifted*
    system (one step per period, the p measurements of a period as one vector, with
    the correlation between the process noise inside the period and those measurements),
    polished by three exact sequential passes over the period.

    Returns
    -------
    dict
        ``P`` (p, dim, dim) priors, ``K`` (p, dim) gains, ``S`` (p,) innovation
        variances, ``Fg`` (p, dim, dim) ``F^pat[r]``, ``Ab`` (p, dim, dim) prior-to-prior
        closed loops ``F^pat[r] (I - K_r H)``, ``IKH`` (p, dim, dim) ``I - K_r H``.
    """
    p, dim = len(pat), F.shape[0]
    cache = {}
    for g in set(int(g) for g in pat):
        cache[g] = (np.linalg.matrix_power(F, g), discrete_noise_sum(F, Q, g))
    Fg = np.stack([cache[int(g)][0] for g in pat])
    Qg = np.stack([cache[int(g)][1] for g in pat])
    if p == 1:
        P0, _, _ = steady_state(Fg[0], Qg[0], H, R)
    else:
        Ft = [np.eye(dim)]                    # F^{t_r}
        Sig = [np.zeros((dim, dim))]          # noise covariance accumulated over [0, t_r)
        for r in range(p):
            Ft.append(Fg[r] @ Ft[-1])
            Sig.append(Fg[r] @ Sig[-1] @ Fg[r].T + Qg[r])

        def between(a, b):                    # F^{t_b - t_a}, a <= b
            M = np.eye(dim)
            for r in range(a, b):
                M = Fg[r] @ M
            return M

        A = Ft[p]
        Cl = np.stack([H @ Ft[r] for r in range(p)])
        Rv = np.zeros((p, p))
        Swv = np.zeros((dim, p))
        for r in range(p):
            for q in range(r + 1):
                Rv[r, q] = Rv[q, r] = H @ between(q, r) @ Sig[q] @ H
            Rv[r, r] += R
            Swv[:, r] = between(r, p) @ Sig[r] @ H
        P0 = scipy.linalg.solve_discrete_are(A.T, Cl.T, Sig[p], Rv, s=Swv)
        P0 = 0.5 * (P0 + P0.T)
    Ps = np.empty((p, dim, dim))
    Ks = np.empty((p, dim))
    Ss = np.empty(p)
    for sweep in range(4):                    # 3 polishing passes, then the recorded one
        P = P0
        for r in range(p):
            Ps[r] = P
            Pp, Ks[r], Ss[r] = riccati_step(P, H, R)
            P = Fg[r] @ Pp @ Fg[r].T + Qg[r]
            P = 0.5 * (P + P.T)
        P0 = P
    IKH = np.eye(dim)[None] - Ks[:, :, None] * H[None, None, :]
    Ab = np.einsum("rab,rbc->rac", Fg, IKH)
    return {"P": Ps, "K": Ks, "S": Ss, "Fg": Fg, "Ab": Ab, "IKH": IKH}


def _periodic(d, F, Q, H, R, P_first, e_init, pat, C):
    """Exact KF over updates whose gaps repeat ``pat``: periodic steady filter + closed-form transient."""
    U, dim, p = d.shape[0], F.shape[0], len(pat)
    ref = periodic_reference(F, Q, H, R, pat)
    D0 = P_first - ref["P"][0]
    Psi = [np.eye(dim)]
    for r in range(p):
        Psi.append(ref["Ab"][r] @ Psi[-1])
    Phi_per = Psi[p]
    B = -(-U // p)
    Jb = _transient_length(Phi_per, B) if np.abs(D0).max() > 0 else 0
    steady = _SteadyRun(d, ref, e_init)
    out = steady.outputs(C, B)
    while Jb:
        Jc = min(Jb * p, U)
        corr_out, bound = _transient(d[:Jc], ref, D0, Psi, steady.outputs(np.eye(dim), Jb)[:, :Jc].T, e_init,
                                     H, R, C, Jb, Jc)
        if Jc == U or bound < _DROP_TOL:
            out[:, :Jc] = corr_out
            break
        Jb = min(2 * Jb, B)
    return out


class _SteadyRun:
    """The periodic steady-state filter (posterior form) run over blocks of one period.

    Block ``m`` holds updates ``m p + r``.  With ``A+_r = (I - K_r H) F^{pat[r-1]}``:
    ``x+_{m,r} = Phi+_r X_{m-1} + sum_{r'<=r} Gam_{r,r'} d_{m,r'}`` and the block state
    ``X_m = x+_{m,p-1}`` obeys a constant recursion run by Schur sections (lfilter).
    """

    def __init__(self, d, ref, e_init):
        U = d.shape[0]
        K, Fg = ref["K"], ref["Fg"]
        p, dim = K.shape
        self.p, self.U = p, U
        B = -(-U // p)
        dd = np.zeros(B * p)
        dd[:U] = d
        self.D2 = dd.reshape(B, p)
        IKH = ref["IKH"]
        Ap = [IKH[r] @ Fg[(r - 1) % p] for r in range(p)]
        Phi = [Ap[0]]
        for r in range(1, p):
            Phi.append(Ap[r] @ Phi[-1])
        Gam = [[None] * p for _ in range(p)]
        for q in range(p):
            G = K[q]
            for r in range(q, p):
                Gam[r][q] = G
                if r + 1 < p:
                    G = Ap[r + 1] @ G
        self.Phi, self.Gam = Phi, Gam
        X_init = np.linalg.solve(Fg[p - 1], e_init) if np.any(e_init) else np.zeros(dim)
        # real eigenvalues first: the complex pairs end up at the bottom, uncoupled (see _run_sections)
        T, Z, _ = scipy.linalg.schur(Phi[p - 1], output="real", sort=lambda re, im: im == 0.0)
        blocks = _schur_blocks(T)
        if blocks is None:                              # not in standard form: complex Schur
            T, Z = scipy.linalg.schur(Phi[p - 1], output="complex")
            blocks = [(i, 1) for i in range(dim)]
        self.T, self.Z = T, Z
        Zh = Z.conj().T
        y0 = Zh @ X_init
        self.y0 = y0
        cvec = np.stack([Zh @ Gam[p - 1][q] for q in range(p)])    # (p, dim): drive of each Schur coordinate
        self.Y = _run_sections(T, blocks, cvec, self.D2, y0)

    def outputs(self, C, nblocks):
        """``C x+`` at the updates of the first ``nblocks`` blocks, shape (k, min(nblocks p, U))."""
        C = np.atleast_2d(C)
        p, dim = self.p, self.Z.shape[0]
        nb = nblocks
        Y = self.Y[:, :nb]
        cplx = np.iscomplexobj(Y)
        out = np.empty((C.shape[0], nb, p))
        Yprev = None
        if p > 1:
            Yprev = np.empty_like(Y)
            Yprev[:, 0] = self.y0
            Yprev[:, 1:] = Y[:, :-1]
        for k, c in enumerate(C):
            for r in range(p):
                if r == p - 1:
                    coef, src, dterms = c @ self.Z, Y, ()
                else:
                    coef, src = c @ self.Phi[r] @ self.Z, Yprev
                    dterms = [(float(c @ self.Gam[r][q]), q) for q in range(r + 1)]
                acc = _lincomb(coef, src, cplx)
                for w, q in dterms:
                    acc += w * self.D2[:nb, q]
                out[k, :, r] = acc
        return out.reshape(C.shape[0], nb * p)[:, :self.U]


def _schur_blocks(T):
    """Diagonal blocks ``(start, size)`` of a real quasi-triangular Schur form; None if a 2x2 block is not
    in LAPACK's standard form (equal diagonal, off-diagonals of opposite sign)."""
    dim = T.shape[0]
    blocks, i = [], 0
    while i < dim:
        if i + 1 < dim and T[i + 1, i] != 0.0:
            if T[i, i] != T[i + 1, i + 1] or not T[i, i + 1] * T[i + 1, i] < 0:
                return None
            blocks.append((i, 2))
            i += 2
        else:
            blocks.append((i, 1))
            i += 1
    return blocks


def _run_sections(T, blocks, cvec, D2, y0):
    """Solve ``y_m = T y_{m-1} + sum_q cvec[q] D2[m, q]`` from ``y_{-1} = y0`` for quasi-triangular T.

    Bottom-up over the diagonal blocks: a 1x1 block is a first-order real
    :func:`~scipy.signal.lfilter`; a standard 2x2 block ``[[s, b], [c, s]]`` (complex pair)
    is one first-order *complex* lfilter of ``w = y_a + i k y_b`` (``k = sqrt(-b/c)``,
    pole ``s + i k c``), so every section keeps its pole exactly; coupling to later
    blocks enters as a one-sample-delayed drive.
    """
    dim = T.shape[0]
    B, p = D2.shape
    cplx_T = np.iscomplexobj(T)
    Y = np.empty((dim, B), dtype=T.dtype)
    buf_a, buf_b = np.empty(B), np.empty(B)
    for i, sz in reversed(blocks):
        rows = list(range(i, i + sz))
        later = [m for m in range(i + sz, dim) if np.any(T[rows, m] != 0.0)]
        if sz == 1:
            lam, k, c = T[i, i], None, cvec[:, i]
            w0 = y0[i]
        else:
            k = np.sqrt(-T[i, i + 1] / T[i + 1, i])
            lam = T[i, i] + 1j * k * T[i + 1, i]
            c = cvec[:, i] + 1j * k * cvec[:, i + 1]
            w0 = y0[i] + 1j * k * y0[i + 1]
        if p == 1 and not later:
            w = lfilter(np.array([c[0]]), np.array([1.0, -lam]), D2[:, 0], zi=np.array([lam * w0]))[0]
        else:
            if np.iscomplexobj(c) or np.iscomplexobj(Y):
                drv = D2[:, 0] * c[0]
            else:
                drv = np.multiply(D2[:, 0], c[0], out=buf_a)
            for q in range(1, p):
                drv += D2[:, q] * c[q]
            for m in later:
                t = T[i, m] if sz == 1 else T[i, m] + 1j * k * T[i + 1, m]
                drv[0] += t * y0[m]
                if np.iscomplexobj(drv) or np.iscomplexobj(t):
                    drv[1:] += t * Y[m, :-1]
                else:
                    drv[1:] += np.multiply(Y[m, :-1], t, out=buf_b[1:])
            w = lfilter(np.array([1.0]), np.array([1.0, -lam]), drv, zi=np.array([lam * w0]))[0]
        if sz == 1:
            Y[i] = w.real if not cplx_T and np.iscomplexobj(w) else w
        else:
            Y[i] = w.real
            Y[i + 1] = w.imag
            Y[i + 1] /= k
    return Y


def _lincomb(coef, src, cplx):
    if cplx:
        acc = coef[0] * src[0]
        for i in range(1, len(coef)):
            acc += coef[i] * src[i]
        return acc.real.copy()
    acc = coef[0] * src[0]
    for i in range(1, len(coef)):
        acc += coef[i] * src[i]
    return acc


#: Updates per chunk of the transient correction (bounds its memory).
_CHUNK = 1 << 15


def _transient(d, ref, D0, Psi, e_post_ss, e_init, H, R, C, Jb, Jc):
    """Closed-form start-up correction on the first ``Jc`` updates (see the module docstring).

    Returns ``C e+_j`` of the exact filter there and a bound on the part dropped after ``Jc``.
    """
    dim, p = D0.shape[0], len(Psi) - 1
    Sb, PbH, Fg = ref["S"], ref["P"] @ H, ref["Fg"]
    # reference priors e-_i = Fg[phase(i-1)] e+_{i-1}
    e_pr = np.empty((Jc, dim))
    e_pr[0] = e_init
    for r in range(p):
        e_pr[r + 1::p] = e_post_ss[r:Jc - 1:p] @ Fg[r].T
    nu = d - e_pr @ H
    Phi_per = Psi[p]
    Lb = min(Jb, max(1, _CHUNK // p))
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
        h = np.tensordot(Phi, H, axes=([1], [0]))        # (L, dim): H Phi_i
        ph = np.arange(i0, i1) % p
        hw = h / Sb[ph][:, None]
        O = np.empty((L, dim, dim))
        O[0] = O_c
        if L > 1:
            np.cumsum(hw[:-1, :, None] * h[:-1, None, :], axis=0, out=O[1:])
            O[1:] += O_c
        O_c = O[-1] + np.outer(hw[-1], h[-1])
        z = np.empty((L, dim))
        z[0] = z_c
        if L > 1:
            np.cumsum(hw[:-1] * nu[i0:i1 - 1, None], axis=0, out=z[1:])
            z[1:] += z_c
        z_c = z[-1] + hw[-1] * nu[i1 - 1]
        M = (O.reshape(L * dim, dim) @ D0).reshape(L, dim, dim)
        M[:, range(dim), range(dim)] += 1.0              # I + O_i D0
        rhs = np.stack([z, h], axis=2)                   # (L, dim, 2)
        sol = _solve_small(M, rhs)
        Xv = np.tensordot(sol, D0, axes=([1], [1]))      # (L, 2, dim): D0 sol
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
    # Dropped after Jc: the state correction Phi_i X_i z_i (and its effect (I - K H) on e+, a
    # factor <= 2), with ||Phi_i|| <= ||Phi_per^Jb|| (decaying) and X_i z_i converged; the
    # gain correction Phi_i X_i h_i^T is second order in Phi_i.
    bound = 2.0 * np.abs(C).sum(axis=1).max() * dim * np.abs(shift).max() * np.abs(Xz_last).max()
    return out, bound


def _solve_small(M, rhs):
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


def _transient_length(Ab, U):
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


def fill_linear(alpha: np.ndarray, beta: np.ndarray, idx: np.ndarray, n: int, f01: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Angle and bias at every sample from their values at the updates, for an angle/bias block
    ``[[1, f01], [0, 1]]`` (the angle row of ``F^r`` is ``[1, r f01]``, the bias row ``[0, 1]``).

    ``a_k = alpha_j + (k - idx_j) f01 beta_j``, ``b_k = beta_j`` after the last update
    ``idx_j <= k``; zero before the first update.  Shapes (n,) each.
    """
    a_out, b_out = np.zeros(n), np.zeros(n)
    U = idx.size
    if U == 0:
        return a_out, b_out
    start = int(idx[0])
    if U == n - start and idx[-1] == n - 1:
        a_out[start:] = alpha
        b_out[start:] = beta
        return a_out, b_out
    counts = np.diff(np.append(idx, n))
    b_rep = np.repeat(beta, counts)
    r = np.arange(start, n)
    r -= np.repeat(idx, counts)
    a = np.multiply(r, f01)
    a *= b_rep
    a += np.repeat(alpha, counts)
    a_out[start:] = a
    b_out[start:] = b_rep
    return a_out, b_out


def angle_bias_block(F: np.ndarray) -> float | None:
    """``F[0, 1]`` when the angle row of F is ``[1, F01, 0, ...]`` and the bias row ``[0, 1, 0, ...]``, else None."""
    e1 = np.zeros(F.shape[0])
    e1[1] = 1.0
    if F[0, 0] == 1.0 and not np.any(F[0, 2:]) and np.array_equal(F[1], e1):
        return float(F[0, 1])
    return None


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
