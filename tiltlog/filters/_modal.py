"""The every-sample steady-state filter as decoupled modal sections (one first-order ``lfilter`` each).

:class:`tiltlog.filters._periodic._SteadyRun` runs the steady-state error-state recursion
``y_m = T y_{m-1} + c d_m`` in Schur coordinates (``T`` real quasi-triangular).  Solved
bottom-up, each diagonal block is driven by the blocks below it, which costs one pass over the
samples per coupling and a full state array.  When every update is a sample (one phase), the
blocks can be decoupled first: ``T S = S D`` with ``D`` the block diagonal of ``T`` and ``S``
unit upper block-triangular (its off-diagonal blocks solve the Sylvester equations
``T_ii S_ij - S_ij T_jj = -(T_ij + sum_{i<l<j} T_il S_lj)``, Bavely & Stewart), so the modal
coordinates ``m = S^-1 y`` obey ``m_m = D m_{m-1} + S^-1 c d_m``: every real pole is one real
first-order :func:`scipy.signal.lfilter` of the deviations, every complex pair one complex
first-order one (each keeps its pole exactly, as in Schur form), and an output ``w^T y`` is
``(w^T S) m``.  Used only when ``S`` is well conditioned (``cond(S) <= MAX_COND``: the
decoupling then adds at most that factor to the rounding of the Schur form, ~1e-15
relative); otherwise the coupled Schur sections run as before.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from scipy.signal import lfilter

__all__ = ["ModalRun", "MAX_COND"]

#: Largest condition number of the decoupling accepted.
MAX_COND = 100.0


def _decoupling(T: np.ndarray, blocks: list[tuple[int, int]]) -> np.ndarray | None:
    """``S`` (unit upper block-triangular) with ``T S = S D``, D the block diagonal of T; None if ill-conditioned."""
    dim = T.shape[0]
    S = np.eye(dim)
    for jb, (j, nj) in enumerate(blocks):
        cj = slice(j, j + nj)
        for ib in range(jb - 1, -1, -1):
            i, ni = blocks[ib]
            ri = slice(i, i + ni)
            rhs = -T[ri, cj].copy()
            for lb in range(ib + 1, jb):
                lo, nl = blocks[lb]
                rhs -= T[ri, lo:lo + nl] @ S[lo:lo + nl, cj]
            try:
                S[ri, cj] = scipy.linalg.solve_sylvester(T[ri, ri], -T[cj, cj], rhs)
            except (np.linalg.LinAlgError, ValueError):
                return None
    if not np.all(np.isfinite(S)) or np.linalg.cond(S) > MAX_COND:
        return None
    return S


class ModalRun:
    """``y_m = T y_{m-1} + c d_m`` from ``y_{-1} = y0`` (Schur coordinates), as decoupled modal sections.

    Build with :meth:`build` (None when ``T`` does not decouple well); then :meth:`state` gives
    ``y_m`` at one ``m`` and :meth:`outputs` the rows ``W y_m`` over the first ``count`` samples.
    """

    def __init__(self, S, blocks, modes, ks):
        self._S, self._blocks, self._modes, self._ks = S, blocks, modes, ks

    @classmethod
    def build(cls, T: np.ndarray, blocks: list[tuple[int, int]], c: np.ndarray, d: np.ndarray,
              y0: np.ndarray) -> ModalRun | None:
        """Run the sections for real quasi-triangular ``T`` (standard 2x2 blocks), drive ``c`` (dim,) times
        ``d`` (n,); None when the decoupling is ill-conditioned (the caller keeps the coupled sections)."""
        if np.iscomplexobj(T):
            return None
        S = _decoupling(T, blocks)
        if S is None:
            return None
        g = np.linalg.solve(S, c)
        m0 = np.linalg.solve(S, y0)
        modes, ks = [], []
        for i, sz in blocks:
            if sz == 1:
                lam, gi, w0, k = T[i, i], g[i], m0[i], None
            else:        # [[s, b], [c, s]]: w = m_a + i k m_b, pole s + i k c (see _periodic._run_sections)
                k = np.sqrt(-T[i, i + 1] / T[i + 1, i])
                lam = T[i, i] + 1j * k * T[i + 1, i]
                gi, w0 = g[i] + 1j * k * g[i + 1], m0[i] + 1j * k * m0[i + 1]
            modes.append(lfilter(np.array([gi]), np.array([1.0, -lam]), d, zi=np.array([lam * w0]))[0])
            ks.append(k)
        return cls(S, blocks, modes, ks)

    def state(self, m: int) -> np.ndarray:
        """``y_m`` (Schur coordinates), shape (dim,)."""
        mv = np.empty(self._S.shape[0])
        for (i, sz), w, k in zip(self._blocks, self._modes, self._ks):
            if sz == 1:
                mv[i] = w[m].real
            else:
                mv[i], mv[i + 1] = w[m].real, w[m].imag / k
        return self._S @ mv

    def outputs(self, W: np.ndarray, count: int) -> np.ndarray:
        """``W y_m`` for ``m < count``, shape (k, count), for real rows ``W`` (k, dim)."""
        V = np.atleast_2d(W) @ self._S
        out = np.empty((V.shape[0], count))
        started = [False] * V.shape[0]
        tmp = np.empty(count)
        for (i, sz), w, k in zip(self._blocks, self._modes, self._ks):
            parts = [(w[:count].real, V[:, i])] if sz == 1 else \
                [(w[:count].real, V[:, i]), (w[:count].imag, V[:, i + 1] / k)]
            for src, coef in parts:
                for r, a in enumerate(coef):
                    if a == 0.0:
                        continue
                    if started[r]:
                        np.multiply(src, a, out=tmp)
                        out[r] += tmp
                    else:
                        np.multiply(src, a, out=out[r])
                        started[r] = True
        for r_unset in np.flatnonzero(np.logical_not(started)):
            out[r_unset] = 0.0
        return out
