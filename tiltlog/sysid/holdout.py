"""Choosing the sensor's lag family by how well each predicts stretches of the log it was not fitted on.

In-sample criteria (BIC, a residual ratio) favour the more flexible family: on a run that moves
only slowly, a first-order 0.5 Hz sensor with 0.25 s pure delay came out second order with
0.18 s pure delay, and over simulated rigs a first-order sensor was called second order on 5 of
8 logs. Here every family refined in the time domain (:mod:`tiltlog.sysid.refine`) is refitted
:data:`N_FOLDS` times, each time without one contiguous block of every log (blocked
cross-validation in time: neighbouring samples are strongly correlated, so a random split would
leak), and scored by the squared error of its prediction of the block left out -- the tilt's gain
and offset fitted on the rest as well.

The rule is the "one standard error" rule: the family with the lowest held-out error wins, unless
a family with fewer parameters predicts within one standard error of it (the standard error of
the per-fold differences), or within :data:`MIN_GAIN` of it; then the simpler one does. The
margin is there because every family misses the same small effects of a real sensor (its
discrete filter at its own clock, the hold, the centripetal term, quantisation): a more flexible
family absorbs a little of them in every fold alike -- on ``tiltlog simulate``'s first-order
rigs a second order predicted 1-3 % better, consistently, with a 40 ms wrong pure delay. A lag whose delay split the band cannot
resolve thus goes to the simpler family -- and ``identify`` warns that the split is not known.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tiltlog.sysid.model import SensorModel
from tiltlog.sysid.output_error import gain_offset, refine_params, residuals

__all__ = ["HoldOut", "N_FOLDS", "MIN_GAIN", "PLAUSIBLE_MARGIN", "fold_masks", "choose_by_holdout", "held_out_sse"]

#: Contiguous blocks per log; each is held out once.
N_FOLDS = 5
#: Evaluations per parameter of a fold's refit (it starts from the full fit, close to its optimum).
_FOLD_NFEV_PER_PARAM = 12
#: A more flexible family must predict held-out stretches this much better (fraction of the error).
MIN_GAIN = 0.05
#: Families within this fraction of the best held-out error are *plausible*: the intervals cover them
#: all and the delay/lag warning compares them (on a rig whose accelerometer sits 8 cm from the pivot,
#: a second order predicted 7 % better than the true first order, with a 75 ms wrong pure delay).
PLAUSIBLE_MARGIN = 0.15
#: Lag parameters + acceleration term of each family, for the tie-break towards the simpler one.
_COMPLEXITY = {"none": 0, "first_order": 1, "moving_average": 1, "second_order": 2}


@dataclass(frozen=True)
class HoldOut:
    """The held-out comparison of the families.

    Attributes
    ----------
    chosen : str
        The family the rule chose.
    sse : dict
        ``kind -> held-out sum of squared prediction errors`` (deg^2), over all folds.
    fold_sse : dict
        ``kind -> tuple`` of the per-fold sums.
    equivalent : tuple of str
        The families that predict within one standard error of the best (the chosen one among them).
    best : str
        The family with the lowest held-out error.
    plausible : tuple of str
        The families within :data:`PLAUSIBLE_MARGIN` of the best (a superset of ``equivalent``).
    """

    chosen: str
    sse: dict = field(default_factory=dict)
    fold_sse: dict = field(default_factory=dict)
    equivalent: tuple[str, ...] = ()
    best: str = ""
    plausible: tuple[str, ...] = ()


def fold_masks(stretches, n_folds: int = N_FOLDS) -> list[tuple[list[np.ndarray], list[np.ndarray]]]:
    """``(fit masks, held-out masks)`` per fold: fold ``j`` holds out the ``j``-th contiguous block of every log."""
    folds = []
    for j in range(n_folds):
        fit, held = [], []
        for st in stretches:
            idx = np.flatnonzero(st.use)
            edges = np.linspace(0, idx.size, n_folds + 1).astype(int)
            h = np.zeros_like(st.use)
            h[idx[edges[j]:edges[j + 1]]] = True
            fit.append(st.use & ~h)
            held.append(h)
        folds.append((fit, held))
    return folds


def choose_by_holdout(fitted: dict, stretches, folds, preferred: str) -> HoldOut:
    """Refit each family on every fold's training part and choose by the held-out prediction error.

    Parameters
    ----------
    fitted : dict
        ``kind -> scipy OptimizeResult`` of the full fit (:func:`tiltlog.sysid.refine.refine_params`).
    stretches : list of Stretch
        The logs' stretches.
    folds : list
        :func:`fold_masks`.
    preferred : str
        Breaks an exact tie (the frequency-domain fit's choice).

    Returns
    -------
    HoldOut
    """

    fold_sse: dict[str, np.ndarray] = {}
    for kind, res in fitted.items():
        errs = []
        for fit_m, held_m in folds:
            try:
                r = refine_params(kind, res.x, stretches, fit_m, max_nfev_per_param=_FOLD_NFEV_PER_PARAM)
                e = residuals(kind, r.x, stretches, fit_m, held_m)
                errs.append(float(np.sum(e**2)))
            except (ValueError, np.linalg.LinAlgError):
                errs.append(math.inf)
        fold_sse[kind] = np.array(errs)
    total = {k: float(v.sum()) for k, v in fold_sse.items()}
    best = min(total, key=lambda k: (total[k], k != preferred))
    k_folds = len(folds)
    equivalent = []
    for kind, e in fold_sse.items():
        d = e - fold_sse[best]
        if not np.all(np.isfinite(d)):
            continue
        se = float(np.std(d, ddof=1) / math.sqrt(k_folds)) if k_folds > 1 else 0.0
        if d.mean() <= max(se, MIN_GAIN * float(fold_sse[best].mean())):
            equivalent.append(kind)
    chosen = min(equivalent, key=lambda k: (_COMPLEXITY.get(k, 9), total[k]))
    plausible = [k for k in total if total[k] <= (1.0 + PLAUSIBLE_MARGIN) * total[best]]
    plausible += [k for k in equivalent if k not in plausible]
    return HoldOut(chosen=chosen, sse=total, fold_sse={k: tuple(float(x) for x in v) for k, v in fold_sse.items()},
                   equivalent=tuple(sorted(equivalent, key=lambda k: total[k])), best=best,
                   plausible=tuple(sorted(plausible, key=lambda k: total[k])))


def held_out_sse(model: SensorModel, stretches, n_folds: int = N_FOLDS) -> tuple[float, ...]:
    """Per fold of :func:`fold_masks`, the squared error of ``model``'s prediction of the block left out.

    The model is taken as it is (nothing of it is fitted here): only the tilt's gain and offset are
    fitted on the rest of each log, as :func:`choose_by_holdout` does for the refitted families.
    For a model identified on *another* log this is a genuinely held-out score, comparable
    fold by fold with :attr:`HoldOut.fold_sse` of the log's own families on the same ``stretches``.
    """
    out = []
    for fit_m, held_m in fold_masks(stretches, n_folds):
        total = 0.0
        for st, fm, hm in zip(stretches, fit_m, held_m):
            yh = st.pred(model)
            g, c, _ = gain_offset(yh, st, fm)
            total += float(np.sum((st.y[hm] - (g * yh[hm] + c)) ** 2))
        out.append(total)
    return tuple(out)
