"""Seconds <-> samples: the one place a duration becomes a count of samples of a base rate."""

from __future__ import annotations

__all__ = ["to_samples", "to_seconds"]


def to_samples(seconds: float, sample_rate_hz: float) -> int:
    """``round(seconds * sample_rate_hz)``: a duration in whole samples of ``sample_rate_hz`` (half to even)."""
    return int(round(float(seconds) * sample_rate_hz))


def to_seconds(samples: float, sample_rate_hz: float) -> float:
    """``samples / sample_rate_hz``: a count of samples of ``sample_rate_hz`` in seconds."""
    return float(samples) / sample_rate_hz
