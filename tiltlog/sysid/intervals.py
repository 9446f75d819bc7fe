"""90 % intervals of an identified model: the fit's own covariance, with scores summed over contiguous blocks.

The time-domain fit (:mod:`tiltlog.sysid.refine`) minimises ``sum r_t^2`` over the parameters
``x`` (pure delay, lag, acceleration term; the gain and offset are solved inside). Its
Gauss-Newton covariance is the sandwich

    cov(x) = (J^T J)^-1  M  (J^T J)^-1,      M = sum_b s_b s_b^T,   s_b = sum_{t in b} J_t r_t

with the score ``J_t r_t`` summed over contiguous blocks ``b`` of about :data:`BLOCK_S` seconds
(batch means): neighbouring residuals are strongly correlated (every family misses the same slow
effects, the noise is low-passed), and a covariance that assumes white residuals
(``s^2 (J^T J)^-1``) is several times too narrow. The block sums carry the correlation within a
block; blocks much longer than it are nearly independent. It is what a block bootstrap of the
scores estimates, without refitting.

The interval of a parameter is ``x +- t_{0.95, B-1} sd`` (Student's t over the ``B`` blocks: a
10 s log has few, and its intervals widen accordingly); those of derived figures (bandwidth,
group delay, lever arm) are the 5 % and 95 % points of the figure over draws of ``x`` from that
distribution (seeded), clipped to the parameters' bounds.

Two things no covariance sees are added. (1) *Which family*: when several families predict
held-out stretches equally well (:mod:`tiltlog.sysid.holdout`), the pure delay, group delay,
bandwidth and lever arm get the union of their intervals (the split of the group delay is then
not known, and the interval says so). (2) *Model error floors*: the time a held tilt's value
appeared is only known within its update period, so the pure delay's (and group delay's)
half-width is at least half the hold (or half a sample); and a real sensor is no exact member of
a family (its filter runs at its own clock, the accelerometer reads atan2 with the centripetal
term), so a lag figure's half-width is at least :data:`LAG_FLOOR_REL` of it, the lever arm's
:data:`ARM_FLOOR_M`. The floors were set on the first 12 cases of the coverage study and checked
on the others (``studies/sysid_coverage.py``, ``studies/SYSID_COVERAGE.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from tiltlog.sysid.output_error import model_of

__all__ = ["Intervals", "LEVEL", "BLOCK_S", "LAG_FLOOR_REL", "ARM_FLOOR_M", "model_intervals", "block_sandwich",
           "union"]

#: Two-sided level of every interval.
LEVEL = 0.90
#: Length of the blocks the scores are summed over, s.
BLOCK_S = 2.0
_MIN_BLOCKS_PER_LOG = 4
_MAX_BLOCKS_PER_LOG = 40
_DRAWS = 2000
#: Smallest relative half-width of a lag figure (time constant, window, f0, bandwidth).
LAG_FLOOR_REL = 0.04
#: Smallest half-width of the lever arm, m.
ARM_FLOOR_M = 0.005
_LAG_FIGURES = ("tau_s", "window_s", "f0_hz", "zeta", "bandwidth_hz")


@dataclass(frozen=True)
class Intervals:
    """Two-sided intervals of identified figures.

    Attributes
    ----------
    level : float
        0.90.
    ranges : dict
        ``name -> (low, high)``: ``delay_s``, the lag's parameters (``tau_s``, ``f0_hz``, ``zeta``,
        ``window_s``), ``bandwidth_hz``, ``group_delay_s``, ``lever_arm_m``.
    n_blocks : int
        Contiguous blocks the covariance was estimated over.
    """

    level: float = LEVEL
    ranges: dict = field(default_factory=dict)
    n_blocks: int = 0

    def get(self, name: str) -> tuple[float, float] | None:
        """The interval of ``name`` or None."""
        return self.ranges.get(name)

    def covers(self, name: str, value: float) -> bool:
        """Whether ``value`` lies in the interval of ``name`` (False when there is none)."""
        r = self.ranges.get(name)
        return r is not None and r[0] <= value <= r[1]

    def to_dict(self) -> dict:
        """``{name: [low, high]}``, JSON-safe (an infinite end is None)."""
        return {k: [None if not math.isfinite(v) else float(v) for v in r] for k, r in self.ranges.items()}


def _blocks(stretches) -> list[np.ndarray]:
    """Block index of every residual (the concatenation of each stretch's used samples)."""
    out, base = [], 0
    for st in stretches:
        n = int(np.count_nonzero(st.use))
        nb = int(np.clip(math.floor(n / st.fs / BLOCK_S), _MIN_BLOCKS_PER_LOG, _MAX_BLOCKS_PER_LOG))
        out.append(base + np.minimum((np.arange(n) * nb) // max(n, 1), nb - 1))
        base += nb
    return out


def block_sandwich(jac: np.ndarray, resid: np.ndarray, block: np.ndarray) -> tuple[np.ndarray, int]:
    """Covariance of least-squares parameters with block-summed scores; returns ``(cov, n_blocks)``.

    Parameters
    ----------
    jac : numpy.ndarray
        Jacobian of the residuals at the optimum, shape (n, p).
    resid : numpy.ndarray
        Residuals, shape (n,).
    block : numpy.ndarray
        Integer block label of each residual, shape (n,).
    """
    jac = np.asarray(jac, dtype=float)
    nd = np.asarray(block).size       # rows after the data's are prior rows: in the bread, not the meat
    score = jac[:nd] * np.asarray(resid, dtype=float)[:nd, None]
    labels, inv = np.unique(block, return_inverse=True)
    s = np.zeros((labels.size, jac.shape[1]))
    np.add.at(s, inv, score)
    s -= s.mean(axis=0)               # ~0 at the optimum; removes what a bound leaves
    nb = labels.size
    meat = s.T @ s * nb / max(nb - 1, 1)
    bread = np.linalg.pinv(jac.T @ jac)
    return bread @ meat @ bread, nb


def union(a: Intervals | None, b: Intervals | None, names=("delay_s", "group_delay_s", "bandwidth_hz",
                                                            "lever_arm_m")) -> Intervals | None:
    """``a`` with the ranges of ``names`` widened to cover ``b``'s too (a figure ``b`` lacks is unbounded)."""
    if a is None or b is None:
        return a
    out = dict(a.ranges)
    for k in names:
        if k not in out:
            continue
        r = b.ranges.get(k, (0.0, math.inf) if k == "bandwidth_hz" else None)
        if r is not None:
            out[k] = (min(out[k][0], r[0]), max(out[k][1], r[1]))
    return Intervals(level=a.level, ranges=out, n_blocks=a.n_blocks)


def _floored(name: str, value: float, r: tuple[float, float], delay_floor_s: float) -> tuple[float, float]:
    if name in ("delay_s", "group_delay_s"):
        h = delay_floor_s
    elif name in _LAG_FIGURES:
        h = LAG_FLOOR_REL * abs(value) if math.isfinite(value) else 0.0
    elif name == "lever_arm_m":
        h = ARM_FLOOR_M
    else:
        h = 0.0
    lo, hi = min(r[0], value - h), max(r[1], value + h)
    return (max(lo, 0.0), hi)


def model_intervals(kind: str, res, stretches, keys: tuple[str, ...], bounds: dict,
                    level: float = LEVEL, seed: int = 0, delay_floor_s: float = 0.0) -> Intervals | None:
    """Intervals of the model fitted by ``res`` (a :func:`scipy.optimize.least_squares` result).

    Parameters
    ----------
    kind : str
        The family.
    res : OptimizeResult
        The full fit (``x``, ``fun``, ``jac``).
    stretches : list of Stretch
        What it was fitted on (their used samples, concatenated, are ``res.fun``).
    keys : tuple of str
        Names of ``res.x`` (``delay_s``, lag parameters, ``accel_s2``).
    bounds : dict
        ``name -> (low, high)``.
    delay_floor_s : float
        Smallest half-width of the delays' intervals (half the hold, or half a sample).

    Returns
    -------
    Intervals or None
        None when the Jacobian is degenerate.
    """

    jac = np.asarray(res.jac, dtype=float)
    if jac.shape[0] != res.fun.size or not np.all(np.isfinite(jac)):
        return None
    cov, nb = block_sandwich(jac, res.fun, np.concatenate(_blocks(stretches)))
    if not np.all(np.isfinite(cov)):
        return None
    z = stats.norm.ppf(0.5 + level / 2)
    t = stats.t.ppf(0.5 + level / 2, max(nb - 1, 1))
    x = np.asarray(res.x, dtype=float)
    lo = np.array([bounds[k][0] for k in keys])
    hi = np.array([bounds[k][1] for k in keys])
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    ranges = {k: (float(max(x[i] - t * sd[i], lo[i])), float(min(x[i] + t * sd[i], hi[i])))
              for i, k in enumerate(keys) if k != "accel_s2"}
    # derived figures: draws from the (t-widened) normal, clipped to the bounds
    w, v = np.linalg.eigh(0.5 * (cov + cov.T))
    root = v * np.sqrt(np.clip(w, 0.0, None))
    rng = np.random.default_rng(seed)
    draws = np.clip(x + (t / z) * rng.standard_normal((_DRAWS, x.size)) @ root.T, lo, hi)
    figs = {"bandwidth_hz": [], "group_delay_s": [], "lever_arm_m": []}
    for p in draws:
        m = model_of(kind, p)
        figs["bandwidth_hz"].append(m.bandwidth_hz)
        figs["group_delay_s"].append(m.group_delay_s)
        figs["lever_arm_m"].append(m.lever_arm_m)
    q = (50 * (1 - level), 50 * (1 + level))
    for name, vals in figs.items():
        a = np.asarray(vals, dtype=float)
        if name == "bandwidth_hz" and kind == "none":
            continue
        ranges[name] = tuple(float(u) for u in np.percentile(a, q))
    m = model_of(kind, x)
    est = {"bandwidth_hz": m.bandwidth_hz, "group_delay_s": m.group_delay_s, "lever_arm_m": m.lever_arm_m,
           **{k: float(v) for k, v in zip(keys, x)}}
    ranges = {k: _floored(k, est[k], r, delay_floor_s) for k, r in ranges.items()}
    return Intervals(level=level, ranges=ranges, n_blocks=int(nb))
