"""Option types and checks of the ``tiltlog`` commands: ranges for numeric options, limits set by the log.

A bad value is a one-line error that names the option (click's ``BadParameter``, turned into one
line by :mod:`tiltlog.cli`), or a :class:`~tiltlog.errors.TiltlogError` naming the log.
"""

from __future__ import annotations

import math

import click

from tiltlog.errors import TiltlogError

__all__ = ["Number", "MAX_RATE_HZ", "POSITIVE", "NONNEGATIVE", "POSITIVE_OR_INF", "check_against_log"]


class Number(click.ParamType):
    """A float option with a range: NaN is refused, inf only where it means something.

    Parameters
    ----------
    low : float
        Lower bound.
    open_low : bool
        ``value > low`` (else ``>=``).
    allow_inf : bool
        Accept ``inf`` (e.g. ``--A2 inf``, ``--gyro-range inf``).
    high : float
        Upper bound (inclusive).
    """

    name = "number"

    def __init__(self, low: float = 0.0, open_low: bool = True, allow_inf: bool = False,
                 high: float = float("inf")) -> None:
        self.low, self.open_low, self.allow_inf, self.high = low, open_low, allow_inf, high

    def convert(self, value, param, ctx):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            x = float(value)
        else:
            try:
                x = float(str(value).strip())
            except ValueError:
                self.fail(f"{value!r} is not a number", param, ctx)
        if math.isnan(x):
            self.fail("must be a number, not nan", param, ctx)
        if math.isinf(x) and not (self.allow_inf and x > 0):
            self.fail(f"must be finite, not {value}", param, ctx)
        if (x <= self.low) if self.open_low else (x < self.low):
            self.fail(f"must be {'>' if self.open_low else '>='} {self.low:g}, not {value}", param, ctx)
        if x > self.high:
            self.fail(f"must be <= {self.high:g}, not {value}", param, ctx)
        return x


#: The highest ``--rate``: far above any tilt rig, low enough that a grid cannot exhaust memory
#: on an hour-long log by accident.
MAX_RATE_HZ = 100_000.0
POSITIVE = Number(0.0, open_low=True)
NONNEGATIVE = Number(0.0, open_low=False)
POSITIVE_OR_INF = Number(0.0, open_low=True, allow_inf=True)


def check_against_log(log, log_path: str, *, delay=None, skip_s=None, gyro_lag_s=None) -> None:
    """Options that only make sense within the log's length (checked after reading, before any work)."""
    dur = log.duration_s
    if isinstance(delay, int) and delay >= log.n_samples:
        raise TiltlogError(f"{log_path}: --delay {delay} samples is longer than the log "
                           f"({log.n_samples} samples, {dur:.3g} s at {log.sample_rate_hz:g} Hz)")
    if skip_s is not None and skip_s >= dur:
        raise TiltlogError(f"{log_path}: --skip {skip_s:g} s leaves no samples to evaluate (the log lasts {dur:.3g} s)")
    if gyro_lag_s is not None and gyro_lag_s >= dur:
        raise TiltlogError(f"{log_path}: --gyro-lag {gyro_lag_s:g} s is longer than the log ({dur:.3g} s)")
