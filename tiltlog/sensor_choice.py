"""Which sensor model a params file's methods run with on a new log: the file's or the log's own.

A params file carries the sensor model of the log(s) it was identified on, with that
identification's excited band and 90 % intervals. That model is only known inside the band that
log excited: tuned on a swing (one frequency), the file says family ``none`` with the whole group
delay as pure delay, which is wrong at every other frequency (``studies/RESULTS_heldout.md``). A
new log that has an encoder is evidence too, so ``report --params`` (and ``check``) weigh the two
by how well each **predicts the new log's tilt on stretches it was not fitted on**:

* the file's model is scored as it is (:func:`tiltlog.sysid.holdout.held_out_sse`: only the
  tilt's gain and offset are fitted, on the rest of each block split) -- it has never seen this
  log, so this is a genuinely held-out score;
* the log's own identification is scored by its blocked cross-validation (the chosen family
  refitted without each block, :attr:`tiltlog.sysid.holdout.HoldOut.fold_sse`), on the same
  five blocks.

The log's own model is used when it predicts better by more than one standard error of the
per-block differences and by more than :data:`tiltlog.sysid.holdout.MIN_GAIN` (5 %) -- the rule
that chooses a lag family -- and also when the two **agree**: same family, and each one's pure
delay and lag inside the other's 90 % interval. Then the file adds nothing this log does not show,
and the log's own model was fitted in the band this log excites. (An earlier rule ran their
inverse-variance mean there; the marginal intervals ignore how strongly pure delay and lag trade
against each other, so the mean of two models on one valley's floor can lie off it: tuned on
``one_direction.mcap`` and replayed on ``swing.csv`` it gave ``model`` 0.31 deg RMS against 0.215
for the file as is and 0.19 for the log's own, and it held 12 of the 13 misses of the study's
"within 5 % of ``model``" target, ``studies/RESULTS_heldout.md``.)

A tie (neither clearly better) means this log cannot tell the two apart by prediction. Then the
model whose pure delay is **better determined** runs: the log's own when its 90 % interval for
the pure delay is at most :data:`TIE_INTERVAL_RATIO` (half) as wide as the file's, otherwise the
file's (its parameters were tuned with its model; an old file without intervals keeps it too).
Prediction error cannot separate two models that trade pure delay against lag along one valley,
but the interval says which identification pinned the split down. Measured on the study's ties:
a file tuned on three slow BROAD runs, held out on a fast one (held-out error 3.6 % apart;
intervals 28 against 13 ms), ran 4.13 deg where the fast run's own model gives 2.65; where the
file's interval was the narrower one (tuned on a one-direction run, held out on a swing: 50 against
356 ms) the file's model was the right one (0.77 deg against 1.17).

The noise parameters are never swapped here (they once were: with the log's own model, the method
tables' model-coupled keys became the log's data-driven starting values, which on a user's rig were
worse than the CLI defaults -- the tuning was thrown away). This module only says which sensor model
describes the log better; :func:`tiltlog.resolve.resolve_filter` then runs the file's tuned values on
the file's model, the tuned values on the log's own model (when this choice is ``log``) and the
untuned CLI defaults on the log's encoder, and the lowest RMS runs, said in words. Without an encoder
(or when the log cannot be identified) the file's model is used as it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tiltlog.log import Log
from tiltlog.paramset import Identified, ParamSet
from tiltlog.sysid.holdout import MIN_GAIN, held_out_sse

__all__ = ["SensorChoice", "choose_sensor", "USED", "TIE_INTERVAL_RATIO"]

#: The possible values of :attr:`SensorChoice.used`.
USED = ("file", "log")
#: On a tie, the log's own model runs when its pure-delay interval is at most this fraction of the file's width.
TIE_INTERVAL_RATIO = 0.5


@dataclass(frozen=True)
class SensorChoice:
    """The sensor model a params file's methods run with on one log, and why.

    Attributes
    ----------
    used : str
        ``"file"`` or ``"log"`` (the log's own identification).
    identified : Identified
        What the methods run with.
    reason : str
        One sentence: why.
    file_held_out_sse_deg2, log_held_out_sse_deg2 : float or None
        The two models' held-out squared prediction errors of this log's tilt, over the same blocks
        (None when not scored).
    """

    used: str
    identified: Identified
    reason: str
    file_held_out_sse_deg2: float | None = None
    log_held_out_sse_deg2: float | None = None

    def to_dict(self) -> dict:
        """The ``sensor_choice`` entry of ``metrics.json``."""
        def num(x):
            return float(x) if x is not None and math.isfinite(x) else None

        return {"used": self.used, "reason": self.reason,
                "model": self.identified.sensor.to_dict(),
                "file_held_out_sse_deg2": num(self.file_held_out_sse_deg2),
                "log_held_out_sse_deg2": num(self.log_held_out_sse_deg2)}


def _interval(figures, key: str):
    iv = (figures.get("intervals") or {}).get(key)
    if not isinstance(iv, (list, tuple)) or len(iv) != 2:
        return None
    lo, hi = iv
    if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in (lo, hi)) or hi < lo:
        return None
    return float(lo), float(hi)


def _width(interval) -> float | None:
    return None if interval is None else interval[1] - interval[0]


def _agree(file_id: Identified, log_id: Identified) -> bool:
    """Same family, and the pure delay and every lag parameter of each inside the other's 90 % interval."""
    a, b = file_id.sensor, log_id.sensor
    if a.kind != b.kind:
        return False
    keys = ("delay_s", *a.params().keys()) if a.kind != "none" else ("delay_s",)
    for k in keys:
        if k == "accel_s2":
            continue
        ia, ib = _interval(file_id.figures, k), _interval(log_id.figures, k)
        va, vb = getattr(a, k), getattr(b, k)
        if ia is None or ib is None or not (ia[0] <= vb <= ia[1] and ib[0] <= va <= ib[1]):
            return False
    return True


def choose_sensor(log: Log, paramset: ParamSet, identification=None, identify_error: str | None = None) -> SensorChoice:
    """Weigh the params file's sensor model against ``log``'s own identification (see the module docstring).

    Parameters
    ----------
    log : Log
        The new log.
    paramset : ParamSet
        The params file; its ``identified`` must be set.
    identification : tiltlog.sysid.identification.Identification, optional
        ``log`` identified by itself (None: without an encoder, or not identifiable).
    identify_error : str, optional
        Why ``log`` could not be identified (for the reason).

    Returns
    -------
    SensorChoice
    """
    file_id = paramset.identified
    if file_id is None:
        raise ValueError("choose_sensor needs a params file with an [identified] table")
    src = paramset.source or "the params file"
    if not log.has_encoder:
        return SensorChoice("file", file_id, f"the sensor model of {src}: no encoder in this log to test it on")
    if identification is None:
        why = f" ({identify_error})" if identify_error else ""
        return SensorChoice("file", file_id, f"the sensor model of {src}: this log could not be identified{why}")
    refined = identification.refined
    if refined is None or refined.holdout is None or not refined.stretches:
        return SensorChoice("file", file_id,
                            f"the sensor model of {src}: this log has no time-domain fit to test it on")
    own = identification.summary()
    log_folds = np.asarray(refined.holdout.fold_sse.get(refined.model.kind, ()), dtype=float)
    file_folds = np.asarray(held_out_sse(file_id.sensor, refined.stretches, len(log_folds) or 5), dtype=float)
    f_sse, l_sse = float(file_folds.sum()), float(log_folds.sum())
    if log_folds.size != file_folds.size or not (np.all(np.isfinite(log_folds)) and np.all(np.isfinite(file_folds))):
        return SensorChoice("file", file_id, f"the sensor model of {src}: the held-out scores are not finite",
                            f_sse, l_sse)
    scores = (f"held-out error of this log's tilt: {src}'s model {f_sse:.4g} deg^2, "
              f"this log's own ({own.sensor.kind.replace('_', ' ')}) {l_sse:.4g} deg^2")
    if _agree(file_id, own):
        return SensorChoice("log", own,
                            f"{src}'s model and this log's own agree within their 90 % intervals: this log's own, "
                            f"fitted in the band it excites ({scores})",
                            f_sse, l_sse)
    d = file_folds - log_folds
    se = float(np.std(d, ddof=1) / math.sqrt(d.size)) if d.size > 1 else 0.0
    if d.mean() > max(se, MIN_GAIN * float(file_folds.mean())):
        return SensorChoice("log", own,
                            f"this log's own identification predicts its tilt clearly better than {src}'s model "
                            f"({scores}) -- tune on both logs together (tiltlog tune A B) for one file that holds on both",
                            f_sse, l_sse)
    file_better = -d.mean() > max(se, MIN_GAIN * float(log_folds.mean()))
    wf, wl = (_width(_interval(i.figures, "delay_s")) for i in (file_id, own))
    if not file_better and wf is not None and wl is not None and wl <= TIE_INTERVAL_RATIO * wf:
        return SensorChoice("log", own,
                            f"{src}'s model and this log's own predict it about as well ({scores}), and this log "
                            f"pins the pure delay down better (90 % interval {1e3 * wl:.3g} ms wide against "
                            f"{1e3 * wf:.3g} ms): this log's own",
                            f_sse, l_sse)
    return SensorChoice("file", file_id,
                        f"the sensor model of {src}: it predicts this log's tilt as well as its own identification "
                        f"or better ({scores})", f_sse, l_sse)
