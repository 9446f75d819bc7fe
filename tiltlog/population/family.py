"""Who is out of family: a robust rule over a population's rows.

The rule, per figure (pure delay, group delay, bandwidth, gyro bias, gyro scale, tilt noise, the
recommended method's RMS error):

1. The population's centre is the **median** and its spread the **scaled MAD**
   (``1.4826 * median(|x - median|)``, the standard deviation of a normal population), floored at
   ``rel_floor * |median|`` and at the figure's own resolution (``abs_floor``) so that a population of
   near-identical units does not flag differences no one could act on.
2. The family's **band** is ``median +- k * spread``, ``k`` at least 3.5 (Iglewicz and Hoaglin's
   modified z-score threshold) and raised with the population's size so that a normal population of
   ``n`` in-family units has a 5 % chance of naming any unit at all for the figure
   (``k = Phi^-1(1 - 0.05 / (2 n))``: 3.5 up to ~100 logs, 3.66 at 200, 4.06 at 1000). A fixed ``k``
   would name a few in-family units of every large fleet by chance alone (3.5: about one per 2,000
   unit-figures).
3. A unit is **out of family** for the figure when its value lies outside the band *and*, where the
   figure has a 90 % interval, the whole interval does: a unit whose own estimate is too uncertain
   to tell is not named.

Why median and MAD rather than mean and standard deviation: the out-of-family units are in the
population whose spread is measured, and a few of them inflate a standard deviation enough to hide
themselves (its breakdown point is 0); the median and the MAD ignore up to half the population.
Below ``min_logs`` values a figure is not judged (said in the summary).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist
from typing import Mapping, Sequence

import numpy as np

__all__ = ["Figure", "FIGURES", "FamilyRule", "FigureSummary", "Outlier", "out_of_family", "summarise"]


@dataclass(frozen=True)
class Figure:
    """One judged figure: its column, its 90 % interval's columns (or None), its label and resolution."""

    column: str
    label: str
    unit: str
    low: str | None = None
    high: str | None = None
    abs_floor: float = 0.0


FIGURES: tuple[Figure, ...] = (
    Figure("delay_s", "pure delay", "s", "delay_low_s", "delay_high_s", abs_floor=0.002),
    Figure("group_delay_s", "group delay", "s", "group_delay_low_s", "group_delay_high_s", abs_floor=0.002),
    Figure("bandwidth_hz", "bandwidth", "Hz", "bandwidth_low_hz", "bandwidth_high_hz", abs_floor=0.005),
    Figure("gyro_bias_dps", "gyro bias", "deg/s", abs_floor=0.02),
    Figure("gyro_scale", "gyro scale", "", "gyro_scale_low", "gyro_scale_high", abs_floor=0.003),
    Figure("tilt_noise_deg", "tilt noise", "deg", abs_floor=0.005),
    Figure("recommended_rms_deg", "recommended method's RMS error", "deg", abs_floor=0.01),
)


@dataclass(frozen=True)
class FamilyRule:
    """The rule's constants (see the module's text)."""

    k: float = 3.5
    false_alarm: float = 0.05
    rel_floor: float = 0.02
    min_logs: int = 5

    def k_for(self, n: int) -> float:
        """The band's half-width in spreads for a population of ``n``: at least :attr:`k`, and wide enough that
        ``n`` normal in-family units name one by chance with probability :attr:`false_alarm`."""
        return max(self.k, NormalDist().inv_cdf(1 - self.false_alarm / (2 * max(n, 1))))

    def describe(self) -> str:
        return (f"outside median +- k x spread (k = {self.k:g}, or more in a large population: a "
                f"{self.false_alarm:.0%} chance of naming any in-family unit of a normal population; spread: "
                f"1.4826 x MAD, at least {self.rel_floor:.0%} of the median and the figure's resolution), with the "
                f"whole 90 % interval outside too where the figure has one; judged with at least {self.min_logs} logs")


@dataclass(frozen=True)
class FigureSummary:
    """A figure over the population: how many logs had it, centre, spread, the band, the range."""

    figure: Figure
    n: int
    median: float
    spread: float
    band: tuple[float, float]
    minimum: float
    maximum: float
    judged: bool
    k: float


@dataclass(frozen=True)
class Outlier:
    """One unit out of family for one figure."""

    log: str
    figure: Figure
    value: float
    interval: tuple[float, float] | None
    median: float
    band: tuple[float, float]
    z: float  # (value - median) / spread: the modified z-score

    def describe(self) -> str:
        unit = f" {self.figure.unit}" if self.figure.unit else ""
        iv = f" (90 % {self.interval[0]:.4g}..{self.interval[1]:.4g})" if self.interval is not None else ""
        side = "above" if self.value > self.median else "below"
        return (f"{self.log}: {self.figure.label} {self.value:.4g}{unit}{iv}, {side} the family's "
                f"{self.band[0]:.4g}..{self.band[1]:.4g}{unit} (median {self.median:.4g})")


def _num(x) -> float:
    if x is None:
        return math.nan
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def summarise(rows: Sequence[Mapping], figure: Figure, rule: FamilyRule = FamilyRule()) -> FigureSummary | None:
    """The population's centre, spread and band for ``figure`` (None: no log has it)."""
    v = np.array([_num(r.get(figure.column)) for r in rows if not r.get("error")], dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return None
    med = float(np.median(v))
    spread = max(1.4826 * float(np.median(np.abs(v - med))), rule.rel_floor * abs(med), figure.abs_floor)
    k = rule.k_for(int(v.size))
    band = (med - k * spread, med + k * spread)
    return FigureSummary(figure, int(v.size), med, spread, band, float(v.min()), float(v.max()),
                         judged=v.size >= rule.min_logs, k=k)


def out_of_family(rows: Sequence[Mapping], rule: FamilyRule = FamilyRule(),
                  figures: Sequence[Figure] = FIGURES) -> tuple[list[Outlier], list[FigureSummary]]:
    """Every (unit, figure) out of family, and each figure's summary (see the module's text for the rule).

    ``rows`` are :meth:`~tiltlog.population.row.SurveyRow.to_dict` mappings; rows with an ``error`` are
    left out of the population.
    """
    outliers: list[Outlier] = []
    summaries: list[FigureSummary] = []
    for fig in figures:
        s = summarise(rows, fig, rule)
        if s is None:
            continue
        summaries.append(s)
        if not s.judged:
            continue
        lo_band, hi_band = s.band
        for r in rows:
            if r.get("error"):
                continue
            x = _num(r.get(fig.column))
            if not math.isfinite(x) or lo_band <= x <= hi_band:
                continue
            iv = None
            if fig.low is not None and fig.high is not None:
                lo, hi = _num(r.get(fig.low)), _num(r.get(fig.high))
                if math.isfinite(lo) and math.isfinite(hi):
                    iv = (lo, hi)
                    if hi >= lo_band and lo <= hi_band:  # the interval reaches the band: cannot tell
                        continue
            outliers.append(Outlier(str(r.get("log")), fig, x, iv, s.median, s.band, (x - s.median) / s.spread))
    return outliers, summaries
