"""States at every sample from the error states at the update instants."""

from __future__ import annotations

import numpy as np

from tiltlog.filters._linear import matrix_powers

__all__ = ["fill_linear", "add_linear", "angle_bias_block", "fill_states"]


def fill_linear(alpha: np.ndarray, beta: np.ndarray, idx: np.ndarray, n: int, f01: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Angle and bias at every sample from their values at the updates, for an angle/bias block
    ``[[1, f01], [0, 1]]`` (the angle row of ``F^r`` is ``[1, r f01]``, the bias row ``[0, 1]``).

    ``a_k = alpha_j + (k - idx_j) f01 beta_j``, ``b_k = beta_j`` after the last update
    ``idx_j <= k``; zero before the first update.  Shapes (n,) each.
    """
    a_out, b_out = np.zeros(n), np.zeros(n)
    add_linear(a_out, b_out, alpha, beta, idx, f01)
    return a_out, b_out


#: Samples per block of :func:`add_linear` (its temporaries stay in cache: 2-3x faster than whole-log ones).
_BLOCK = 1 << 15


def add_linear(angle: np.ndarray, bias: np.ndarray, alpha: np.ndarray, beta: np.ndarray, idx: np.ndarray,
               f01: float) -> None:
    """:func:`fill_linear` in place: ``angle[k] += a_k`` and ``bias[k] = b_k`` from the first update on
    (``angle``, ``bias`` of shape (n,); both untouched before it).

    Runs of whole updates of about :data:`_BLOCK` samples at a time; each value is the same
    expression, ``(k - idx_j) f01 beta_j + alpha_j``, as over the whole log at once.
    """
    U = idx.size
    if U == 0:
        return
    n = angle.shape[0]
    start = int(idx[0])
    if U == n - start and idx[-1] == n - 1:
        angle[start:] += alpha
        bias[start:] = beta
        return
    ends = np.append(idx[1:], n)                # each update holds until the next one
    bounds = np.searchsorted(ends, np.arange(start + _BLOCK, n, _BLOCK), side="left") + 1
    j0 = 0
    for j1 in (*bounds.tolist(), U):
        if j1 <= j0:
            continue
        s0, s1 = int(idx[j0]), int(ends[j1 - 1])
        counts = ends[j0:j1] - idx[j0:j1]
        r = np.arange(s0, s1)
        r -= np.repeat(idx[j0:j1], counts)      # k - idx_j, exact
        a = np.multiply(r, f01)
        b = bias[s0:s1]
        b[:] = np.repeat(beta[j0:j1], counts)
        a *= b
        a += np.repeat(alpha[j0:j1], counts)
        angle[s0:s1] += a
        j0 = j1


def angle_bias_block(F: np.ndarray) -> float | None:
    """``F[0, 1]`` when the angle row of F is ``[1, F01, 0, ...]`` and the bias row ``[0, 1, 0, ...]``, else None."""
    e1 = np.zeros(F.shape[0])
    e1[1] = 1.0
    if F[0, 0] == 1.0 and not np.any(F[0, 2:]) and np.array_equal(F[1], e1):
        return float(F[0, 1])
    return None


def fill_states(e_post: np.ndarray, idx: np.ndarray, n: int, F: np.ndarray,
                rows: tuple[int, ...] = (0, 1)) -> list[np.ndarray]:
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
