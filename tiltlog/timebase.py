"""Seconds <-> samples: the one place a duration becomes a count of samples of a base rate.

A caller holds either the rate (``seconds * rate``) or the period (``seconds / dt``). The two products
differ by an ulp or two, which at a half-sample rounds them apart (0.47 s at 50 Hz: ``0.47 / 0.02``
is 23.499999999999996, ``0.47 * 50`` is 23.5): the same delay would be 23 samples in one module and
24 in another. So a value within a few ulps of a half-integer counts as that half-integer, rounded
half to even, and :func:`to_samples` and :func:`to_samples_dt` agree whatever form the caller has.
"""

from __future__ import annotations

import math

__all__ = ["to_samples", "to_samples_dt", "to_seconds"]

#: How far (in ulps of the half-integer) a product may be from a half-sample and still count as one.
_TIE_ULPS = 4


def _round_samples(x: float) -> int:
    half = math.floor(x) + 0.5
    if abs(x - half) <= _TIE_ULPS * math.ulp(half):
        x = half
    return int(round(x))


def to_samples(seconds: float, sample_rate_hz: float) -> int:
    """``round(seconds * sample_rate_hz)``: a duration in whole samples of ``sample_rate_hz`` (half to even)."""
    return _round_samples(float(seconds) * sample_rate_hz)


def to_samples_dt(seconds: float, dt_s: float) -> int:
    """``round(seconds / dt_s)``: a duration in whole samples of period ``dt_s``; equal to
    ``to_samples(seconds, 1 / dt_s)`` at half-samples too."""
    return _round_samples(float(seconds) / dt_s)


def to_seconds(samples: float, sample_rate_hz: float) -> float:
    """``samples / sample_rate_hz``: a count of samples of ``sample_rate_hz`` in seconds."""
    return float(samples) / sample_rate_hz
