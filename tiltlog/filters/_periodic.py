"""The exact KF over updates whose gaps repeat a pattern (no loop over updates).

Constant spacing, or a periodic pattern such as a 75 Hz tilt held on a 1 kHz log (gaps
13, 13, 14), is solved in two exact parts:

* the *periodic steady-state* filter (prior covariances ``Pb_r`` at the ``p`` phases
  of the pattern, the stabilising solution of the lifted DARE, see
  :func:`periodic_reference`) is run as a block-LTI recursion over periods, by a
  Schur decomposition and first-order :func:`scipy.signal.lfilter` sections
  (:class:`_SteadyRun`); only the requested output rows are formed;
* the start-up transient (``P_first != Pb_0``) is added as the exact closed-form
  correction of :mod:`tiltlog.filters._transient`, evaluated while it is not negligible.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from scipy.signal import lfilter

from tiltlog.filters._linear import discrete_noise_sum, riccati_step, skinny_matmul, steady_state
from tiltlog.filters._modal import ModalRun
from tiltlog.filters._startup import scan_until_switch
from tiltlog.filters._transient import DROP_TOL, GainSwitch, free_response, transient, transient_length

__all__ = ["periodic_reference", "periodic_updates"]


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
    for _sweep in range(4):                    # 3 polishing passes, then the recorded one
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


def periodic_updates(d, F, Q, H, R, P_first, e_init, pat, C):
    """Exact KF over updates whose gaps repeat ``pat``: periodic steady filter + closed-form transient."""
    U, dim, p = d.shape[0], F.shape[0], len(pat)
    ref = periodic_reference(F, Q, H, R, pat)
    D0 = P_first - ref["P"][0]
    Psi = [np.eye(dim)]
    for r in range(p):
        Psi.append(ref["Ab"][r] @ Psi[-1])
    Phi_per = Psi[p]
    B = -(-U // p)
    Jb = transient_length(Phi_per, B) if np.abs(D0).max() > 0 else 0
    steady = _SteadyRun(d, ref, e_init)
    out = steady.outputs(C, B)
    switch = None
    if Jb:
        Ap = [ref["IKH"][r] @ ref["Fg"][(r - 1) % p] for r in range(p)]
        switch = GainSwitch.build(d, ref, D0, Psi, Ap, e_init, H, R, C)
    if switch is not None and not np.any(e_init):
        scanned = scan_until_switch(d, F, Q, H, R, P_first, ref, Psi, switch, pat, steady.block_state, Jb)
        if scanned is not None:     # exact filter on [0, stop) by the blocked scan, then the correction propagates
            e_post, delta = scanned
            stop = e_post.shape[0]
            out[:, :stop] = skinny_matmul(C, e_post.T)
            W = np.stack([C @ ref["IKH"][r] @ Psi[r] for r in range(p)])
            _add_free_response(out, stop, free_response(Phi_per, delta, W, B - stop // p))
            return out
    while Jb:
        Jc = min(Jb * p, U)
        corr_out, bound, stop, delta = transient(d[:Jc], ref, D0, Psi, steady.outputs(np.eye(dim), Jb)[:, :Jc].T,
                                                 e_init, H, R, C, Jb, Jc, switch=switch)
        if delta is not None:       # gains converged at `stop`: the exact correction only propagates from there
            out[:, :stop] = corr_out
            W = np.stack([C @ ref["IKH"][r] @ Psi[r] for r in range(p)])
            _add_free_response(out, stop, free_response(Phi_per, delta, W, B - stop // p))
            break
        if Jc == U or bound < DROP_TOL:
            out[:, :Jc] = corr_out
            break
        Jb = min(2 * Jb, B)
    return out


def _add_free_response(out, stop, resp):
    """``out[:, stop:] +=`` the correction's free response (which ends where it is negligible)."""
    n = min(resp.shape[1], out.shape[1] - stop)
    out[:, stop:stop + n] += resp[:, :n]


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
        if B * p == U:                   # whole periods (always for one phase): a view, read only
            self.D2 = np.asarray(d, dtype=float).reshape(B, p)
        else:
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
        # one phase: decoupled modal sections when well conditioned (no state array, no coupling passes)
        self.modal = ModalRun.build(T, blocks, cvec[0], self.D2[:, 0], y0) if p == 1 else None
        self.Y = None if self.modal is not None else _run_sections(T, blocks, cvec, self.D2, y0)

    def block_state(self, n):
        """Posterior error state at the last update of block ``n - 1`` (update ``n p - 1``)."""
        y = self.modal.state(n - 1) if self.modal is not None else self.Y[:, n - 1]
        return (self.Z @ y).real

    def outputs(self, C, nblocks):
        """``C x+`` at the updates of the first ``nblocks`` blocks, shape (k, min(nblocks p, U))."""
        C = np.atleast_2d(C)
        p = self.p
        nb = nblocks
        if self.modal is not None:       # one phase, real Schur form
            return self.modal.outputs(C @ self.Z, min(nb, self.U))
        Y = self.Y[:, :nb]
        cplx = np.iscomplexobj(Y)
        if p == 1:                       # one product: the outputs are C Z y_m
            W = C @ self.Z
            if cplx:
                return np.ascontiguousarray(skinny_matmul(W, Y).real[:, :self.U])
            return skinny_matmul(W, Y[:, :self.U])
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
