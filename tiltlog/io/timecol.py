"""A CSV time column as exact integer ticks, so that the clock's origin cannot change a result.

A clock that starts at 1.7e9 s (``time.time()``, every ROS 2 bag) leaves float64 a resolution of
0.24 us; differences of such numbers carry that error into every step, rate and hold decision.
So times stay integers until the first one is subtracted:

* an integer column is used as it is (int64);
* a float column is turned back into the decimal integers it was written as: ``value * 10**k``
  rounded, for the smallest ``k`` (0..9) at which every value of the column is such an integer
  to within a few ulps -- checked, not assumed -- while those ulps are still far below 1;
* otherwise (more digits than float64 holds, e.g. ns-resolution epoch seconds) the column is
  parsed again as text, digit by digit (:func:`ticks_from_text`).

Then seconds are ``(ticks - ticks[0]) / (ticks_per_unit * units_per_second)``: the same numbers,
to the last bit, whether the clock started at 0 or at 1.7e9 s.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ticks_from_float", "ticks_from_text", "relative_seconds"]

_MAX_EXACT = 2.0**52
_MAX_DECIMALS = 9
_PROBE = 2000


def _tol(k: int, vmax: float) -> float:
    """How far from an integer ``value * 10**k`` may be from parsing and scaling alone (a few ulps)."""
    return 16.0 * np.finfo(np.float64).eps * vmax * 10.0**k + 1e-9


def _fits(v: np.ndarray, k: int, vmax: float) -> np.ndarray | None:
    """``rint(v * 10**k)`` (float64, integer-valued) when every value is that integer to a few ulps, else None."""
    scaled = v * 10.0**k
    q = np.rint(scaled)
    scaled -= q
    np.abs(scaled, out=scaled)
    return q if float(scaled.max()) <= _tol(k, vmax) else None


def ticks_from_float(v: np.ndarray) -> tuple[np.ndarray, int] | None:
    """The decimal integers a float column was written as, or None when float64 cannot tell.

    Parameters
    ----------
    v : numpy.ndarray
        Finite time values as parsed (float64), shape (n,), n >= 1.

    Returns
    -------
    (ticks, ticks_per_unit) or None
        ``ticks`` integer-valued float64 (exact: below 2**52) with ``v == ticks / ticks_per_unit`` to
        the parser's precision, ``ticks_per_unit`` a power of ten; None when no ``k`` <= 9 fits exactly.
    """
    vmax = float(np.abs(v).max())
    probe = v[:_PROBE]
    for k in range(_MAX_DECIMALS + 1):
        if vmax * 10.0**k >= _MAX_EXACT or _tol(k, vmax) > 0.01:
            return None  # float64 no longer tells the digits apart at this magnitude: the text decides
        if _fits(probe, k, vmax) is not None:
            q = _fits(v, k, vmax)
            if q is not None:
                return q, 10**k
    return None


def ticks_from_text(cells, decimal: str = ".") -> tuple[np.ndarray, int] | None:
    """Parse decimal time strings into integer ticks, digit by digit (no float in between).

    Parameters
    ----------
    cells : pandas.Series of str
        The time cells as written (``"1700000000.123456789"``, ``"-0,5"``).
    decimal : str
        The decimal mark.

    Returns
    -------
    (ticks, ticks_per_unit) or None
        None when a cell is not a plain decimal number (exponent notation, text).
    """
    s = cells.astype(str).str.strip()
    parts = s.str.extract(r"^([+-]?)(\d*)(?:" + ("\\" + decimal) + r"(\d*))?$")
    if parts[1].isna().any() or ((parts[1] == "") & (parts[2].fillna("") == "")).any():
        return None
    frac = parts[2].fillna("")
    k = min(int(frac.str.len().max()) if len(frac) else 0, 18)
    whole = parts[1].str.lstrip("0")
    if (whole.str.len() > 18).any():
        return None  # more than int64 holds: no clock (the caller keeps the float values)
    ip = whole.replace("", "0").astype(np.int64).to_numpy()
    big = float(np.abs(ip).max()) if ip.size else 0.0
    while k > 0 and (big + 1.0) * 10.0**k >= 2.0**62:
        k -= 1  # digits below what int64 can hold at this magnitude (far below a nanosecond)
    fr = frac.str.slice(0, k).str.pad(k, side="right", fillchar="0") if k else None
    ticks = ip * 10**k + (fr.replace("", "0").astype(np.int64).to_numpy() if k else 0)
    ticks = np.where(parts[0].to_numpy() == "-", -ticks, ticks)
    return ticks.astype(np.int64), 10**k


def relative_seconds(ticks: np.ndarray, ticks_per_second: int) -> np.ndarray:
    """Seconds from the first tick: ``(ticks - ticks[0]) / ticks_per_second``.

    ``ticks`` are int64, or integer-valued float64 below 2**52; either way the subtraction is exact.
    """
    if ticks.shape[0] == 0:
        return np.zeros(0)
    rel = ticks - ticks[0]
    if rel.dtype.kind != "f":
        rel = rel.astype(np.float64)
    rel /= float(ticks_per_second)
    return rel
