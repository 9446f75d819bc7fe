"""Long series drawn short: min/max envelopes and the figures' windows, a block of samples at a time.

The report's figures are drawn in forked workers (:mod:`tiltlog.commands.report`). There, every
full-length temporary -- 29 MB for one channel of a 1 h, 1 kHz log -- is fresh memory whose first
touch costs more than the arithmetic on it (measured: the errors figure's seven ``estimate -
encoder`` arrays and their ``abs`` took 0.6 s of its 1.1 s in a worker). So each pass here works
through blocks of at most :data:`BLOCK` samples: the temporaries are small and reused, and the
results are those of the whole-array expressions given in each docstring.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MAX_POINTS", "BLOCK", "envelope", "largest_change_start", "largest_range_start", "spread_percentiles"]

#: Points per drawn line at most (min/max envelope beyond).
MAX_POINTS = 4000
#: Samples per block of a pass over a series.
BLOCK = 1 << 16
#: Samples a percentile for an axis limit is taken from at most (an even subsample beyond).
PERCENTILE_SAMPLES = 200_000


def _values(y: np.ndarray, minus: np.ndarray | None, i0: int, i1: int) -> np.ndarray:
    return y[i0:i1] if minus is None else y[i0:i1] - minus[i0:i1]


def envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS,
             minus: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y - minus)`` decimated to at most ``max_points``: each bucket's min and max, in time order.

    Parameters
    ----------
    t, y : numpy.ndarray
        Times and values, shape (n,).
    max_points : int
        Points returned at most (even).
    minus : numpy.ndarray, optional
        Subtracted from ``y`` sample by sample before decimating (an error against a reference
        without the full-length difference).

    Returns
    -------
    tuple of numpy.ndarray
        The kept times and values. Buckets hold ``ceil(2 n / max_points)`` samples; the last one
        may be shorter, so the end of the log is drawn too. A bucket with a NaN keeps the NaN (a
        gap in the line), as ``argmin`` / ``argmax`` find it first.
    """
    n = y.size
    if n <= max_points:
        return t, _values(y, minus, 0, n)
    b = -(-2 * n // max_points)
    n_full = n // b
    n_buckets = n_full + (1 if n % b else 0)
    idx = np.empty((n_buckets, 2), dtype=np.intp)
    val = np.empty((n_buckets, 2))
    rows = max(1, BLOCK // b)
    for r0 in range(0, n_buckets, rows):
        r1 = min(n_buckets, r0 + rows)
        i0 = r0 * b
        seg = _values(y, minus, i0, min(n, r1 * b))
        full = min(r1, n_full) - r0
        parts = [seg[: full * b].reshape(full, b)] if full > 0 else []
        if r1 > n_full:                                   # the shorter last bucket
            parts.append(seg[full * b :].reshape(1, -1))
        row = r0
        for part in parts:
            imin, imax = part.argmin(axis=1), part.argmax(axis=1)
            k = np.arange(part.shape[0])
            first, second = np.minimum(imin, imax), np.maximum(imin, imax)
            start = (row + k) * b
            idx[row : row + k.size, 0] = start + first
            idx[row : row + k.size, 1] = start + second
            val[row : row + k.size, 0] = part[k, first]
            val[row : row + k.size, 1] = part[k, second]
            row += k.size
    return t[idx.ravel()], val.ravel()


def largest_change_start(x: np.ndarray, k: int) -> int:
    """Where ``x`` changes most over ``k`` steps: the first argmax of ``sum(|diff(x)|[j:j + k])``.

    The same as ``c = concatenate([[0], cumsum(abs(diff(x)))]); argmax(c[k:] - c[:-k])`` (up to
    rounding: each block's sums start from zero), for ``1 <= k <= x.size - 1``.
    """
    n_windows = x.size - k             # windows of k differences among the x.size - 1
    best, where = -np.inf, 0
    for j0 in range(0, n_windows, BLOCK):
        j1 = min(n_windows, j0 + BLOCK)
        d = np.abs(np.diff(x[j0 : j1 + k]))
        c = np.concatenate([[0.0], np.cumsum(d)])
        sums = c[k:] - c[:-k]
        j = int(np.argmax(sums))
        if np.isnan(sums[j]):
            return j0 + j
        if sums[j] > best:
            best, where = float(sums[j]), j0 + j
    return where


def largest_range_start(x: np.ndarray, k: int) -> int:
    """The first argmax of ``maximum_filter1d(x, k) - minimum_filter1d(x, k)`` (scipy.ndimage's defaults).

    Computed over blocks with ``k`` samples of overlap on each side, so every value is exactly the
    whole array's (the ``reflect`` edges only matter at the ends of ``x``, where the blocks end too).
    """
    from scipy.ndimage import maximum_filter1d, minimum_filter1d

    n = x.size
    best, where = -np.inf, 0
    for i0 in range(0, n, BLOCK):
        i1 = min(n, i0 + BLOCK)
        e0, e1 = max(0, i0 - k), min(n, i1 + k)
        ext = x[e0:e1]
        reach = (maximum_filter1d(ext, k) - minimum_filter1d(ext, k))[i0 - e0 : i1 - e0]
        j = int(np.argmax(reach))
        if np.isnan(reach[j]):        # argmax of the whole array stops at its first NaN
            return i0 + j
        if reach[j] > best:
            best, where = float(reach[j]), i0 + j
    return where


def spread_percentiles(x: np.ndarray, q=(2.0, 98.0)) -> np.ndarray:
    """Percentiles ``q`` of ``x`` for an axis limit: of an even subsample when ``x`` is long.

    ``np.percentile`` copies its input; for a limit that keeps a start-up transient off the panel,
    :data:`PERCENTILE_SAMPLES` evenly spaced samples tell the spread as well as millions.
    """
    step = max(1, x.size // PERCENTILE_SAMPLES)
    return np.percentile(x[::step], q)
