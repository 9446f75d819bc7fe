"""``tune``'s search (step 2 of :mod:`tiltlog.tune`): Nelder-Mead in log10 of a method's parameters,
regularised towards the start inside a box, with the delay refined over +-3 samples for the delay-only
methods; the parameters that end on the box are flagged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
from scipy import optimize

from tiltlog.filters import DELAY_METHODS, REGISTRY
from tiltlog.log import Log
from tiltlog.paramset import Identified
from tiltlog.tune_score import Piece, mean_rms

__all__ = ["SearchResult", "search", "SEARCH_SPACE", "BOX_DECADES", "REGULARISATION"]

#: Which rate-free parameters each method's search moves (methods not listed are not tunable).
SEARCH_SPACE: Mapping[str, tuple[str, ...]] = {name: m.searched for name, m in REGISTRY.items() if m.searched}
#: Half-width of the search box around the start, decades of each parameter.
BOX_DECADES: Mapping[str, float] = {"beta_rad_s": 1.0, "A1_deg2": 2.0, "q_angle_deg2_per_s": 2.0,
                                    "q_bias_dps2_per_s": 2.0}
#: Relative cost of one decade (squared) away from the start.
REGULARISATION = 0.02
_BOUND_TOL = 0.05  # decades: closer than this to the box's edge is "on the bound"


@dataclass(frozen=True)
class SearchResult:
    """One regularised search: where it ended, its cost there and at the start, the flags."""

    table: Mapping[str, float]
    rms_start_deg: float
    rms_deg: float
    at_bound: tuple[str, ...]
    evaluations: int


def _simplex(x0: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    # Steps of half a decade (the cost is flat at finer scales), inwards where the start is near a bound.
    s = [x0]
    for i in range(x0.size):
        x = x0.copy()
        x[i] += 0.5 if x0[i] + 0.5 <= hi[i] else -0.5
        s.append(np.clip(x, lo, hi))
    return np.array(s)


def search(method: str, logs: Sequence[Log], pieces: Sequence[Piece], identified: Identified,
           start: Mapping[str, float], *, x_from: Mapping[str, float] | None = None,
           max_evals: int | None = None) -> SearchResult:
    """The regularised, bounded search of ``method``'s parameters on ``pieces`` (see the module docstring).

    ``start`` is the centre of the box and of the penalty; ``x_from`` (default ``start``) where the
    simplex begins (a warm start). Returns the table with the lowest penalised cost.
    """
    names = SEARCH_SPACE[method]
    x0 = np.log10([start[n] for n in names])
    lo = x0 - np.array([BOX_DECADES[n] for n in names])
    hi = x0 + np.array([BOX_DECADES[n] for n in names])
    xs = np.clip(np.log10([(x_from or start)[n] for n in names]), lo, hi)
    evals = 0

    def table_at(x, delay_s=None) -> dict:
        t = {**start, **{n: float(10.0**v) for n, v in zip(names, x)}}
        if delay_s is not None:
            t["delay_s"] = delay_s
        return t

    def cost(x, delay_s=None) -> tuple[float, float]:
        nonlocal evals
        evals += 1
        x = np.clip(x, lo, hi)
        r = mean_rms(method, logs, pieces, table_at(x, delay_s), identified)
        return r * (1.0 + REGULARISATION * float(np.sum((x - x0) ** 2))), r

    c0, r0 = cost(x0)
    res = optimize.minimize(
        lambda x: cost(x)[0], xs, method="Nelder-Mead", bounds=list(zip(lo, hi)),
        options={"maxfev": max_evals or 40 * len(names), "xatol": 0.03, "fatol": 1e-3 * c0,
                 "initial_simplex": _simplex(xs, lo, hi)},
    )
    x_best, c_best = (np.clip(res.x, lo, hi), float(res.fun)) if res.fun < c0 else (x0, c0)
    delay = start.get("delay_s")
    if method in DELAY_METHODS and delay is not None:
        step = 1.0 / logs[pieces[0].log].sample_rate_hz
        best_d = delay
        for k in (-3, -2, -1, 1, 2, 3):
            d = delay + k * step
            if d < 0:
                continue
            c, _ = cost(x_best, d)
            if c < c_best * 0.99:
                c_best, best_d = c, d
        delay = best_d
    table = table_at(x_best, delay)
    r_best = mean_rms(method, logs, pieces, table, identified)
    flags = []
    for n, v, a, b in zip(names, x_best, lo, hi):
        if v <= a + _BOUND_TOL:
            flags.append(f"{n} (lower bound {10 ** a:.3g})")
        elif v >= b - _BOUND_TOL:
            flags.append(f"{n} (upper bound {10 ** b:.3g})")
    return SearchResult(table, r0, r_best, tuple(flags), evals)
