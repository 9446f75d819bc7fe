"""Checks on a channel's own timestamps: duplicates and time going backwards.

Policy (the same for every reader and for :func:`~tiltlog.io.align.align_channels`):

* **Duplicate timestamps** (a step of exactly 0): the later sample is dropped, with a
  warning saying how many and where the first one was.
* **Time going backwards**: when at most :data:`MAX_ISOLATED` samples (and at most
  0.1 % of them) are isolated outliers -- removing that one sample restores order --
  they are dropped with a warning. Anything else (a clock reset, a file
  concatenated from two recordings, shuffled rows) is a :class:`LogFormatError`
  naming the first offending line / sample.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from tiltlog.errors import LogFormatError

__all__ = ["MAX_ISOLATED", "monotonic_keep"]

#: Most isolated backward samples that are dropped rather than reported as an error.
MAX_ISOLATED = 5


def _isolated_drops(t: np.ndarray, back: np.ndarray) -> list[int] | None:
    """Indices whose removal makes ``t`` non-decreasing, one per backward step, or None."""
    drops: list[int] = []
    n = t.shape[0]
    for i in back:  # t[i] < t[i-1]
        prev2 = t[i - 2] if i >= 2 else -np.inf
        nxt = t[i + 1] if i + 1 < n else np.inf
        if t[i - 1] <= nxt:
            drops.append(i)  # t[i] jumped back (the usual suspect)
        elif prev2 <= t[i]:
            drops.append(i - 1)  # t[i-1] jumped forward
        else:
            return None
    return drops


def monotonic_keep(
    t: np.ndarray, where: Callable[[int], str], what: str, per_unit: float = 1.0
) -> tuple[np.ndarray | None, list[str]]:
    """Which samples to keep so that ``t`` is strictly increasing.

    Parameters
    ----------
    t : numpy.ndarray
        Timestamps, shape (n,), any unit (only their order matters).
    where : callable
        ``where(i)`` describes sample ``i`` for people, e.g. ``"line 57"``.
    what : str
        What the timestamps belong to, e.g. ``"column 'time_s'"`` or ``"topic /imu/data"``.
    per_unit : float
        Ticks per unit of the column, for the values an error shows (integer ticks from
        :mod:`tiltlog.io.timecol`).

    Returns
    -------
    keep : numpy.ndarray of bool or None
        Shape (n,); None when every sample is kept (the common case, no copy made).
    warnings : list of str
        One sentence per kind of sample dropped.

    Raises
    ------
    LogFormatError
        Time goes backwards in a way that is not a few isolated samples.
    """
    n = t.shape[0]
    if n < 2:
        return None, []
    d = np.diff(t)
    if bool(np.all(d > 0)):
        return None, []
    warnings: list[str] = []
    keep = np.ones(n, dtype=bool)
    back = np.flatnonzero(d < 0) + 1
    if back.size:
        drops = None
        if back.size <= MAX_ISOLATED and back.size <= max(1, n // 1000):
            drops = _isolated_drops(t, back)
        if drops is None:
            i = int(back[0])
            raise LogFormatError(
                f"time goes backwards in {what} at {where(i)} ({float(t[i - 1]) / per_unit:.15g} then "
                f"{float(t[i]) / per_unit:.15g}; "
                f"{back.size} backward step(s) in all) -- not a few isolated samples, so the log "
                "cannot be put in order safely"
            )
        keep[drops] = False
        ahead = [i for i in drops if i + 1 in set(back)]  # t[i] jumped ahead of both neighbours
        behind = [i for i in drops if i not in ahead]
        for kind, idx in (("goes backwards", behind), ("jumps ahead of the samples after it", ahead)):
            if idx:
                warnings.append(f"dropped {len(idx)} isolated sample(s) whose time {kind} in {what} "
                                f"(first at {where(int(idx[0]))})")
    tk = t[keep]
    idx = np.flatnonzero(keep)
    dup = np.flatnonzero(np.diff(tk) == 0) + 1
    if dup.size:
        keep[idx[dup]] = False
        warnings.append(
            f"dropped {dup.size} sample(s) with a duplicate timestamp in {what} "
            f"(first at {where(int(idx[dup[0]]))}); the first sample of each timestamp is kept"
        )
    if not bool(np.all(np.diff(t[keep]) > 0)):
        i = int(np.flatnonzero(np.diff(t[keep]) <= 0)[0]) + 1
        raise LogFormatError(f"time is not increasing in {what} at {where(int(np.flatnonzero(keep)[i]))}")
    return keep, warnings
