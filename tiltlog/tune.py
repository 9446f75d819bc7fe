"""Parameter search over the filters, judged by held-out error.

1. Starting values from the data (:func:`tiltlog.tune_start.starting_params`): ``q_angle`` and
   ``q_bias`` from the gyro's Allan deviation (angle and rate random walk), ``A1`` from the tilt sensor's noise (rest
   segments, or the residual against the identified model driven by the encoder), ``beta`` from the
   identified bandwidth (``beta = 2 pi f_-3dB``; the paper's 1 rad/s for its 0.16 Hz sensor). With
   several logs, the geometric mean of each log's values. All in rate-free units (the params file's:
   noises as densities, the delay in seconds), so logs at different rates tune together.
2. For each method a search (:func:`tiltlog.tune_search.search`: :func:`scipy.optimize.minimize`,
   Nelder-Mead in log10 of the parameters) of the mean RMS error against the encoder, *regularised* towards the start: the cost
   is ``rms * (1 + 0.02 * sum(decades from the start ** 2))`` inside a box of two decades for the
   noise variances and one for ``beta``. For the delay-only methods the delay is then refined over
   +-3 samples and kept only if that lowers the cost by more than 1 %.
3. The search is judged on data it did not fit (here, :func:`tune_method`): with one log, it fits
   alternate time blocks and is scored on the others (:func:`tiltlog.tune_score.blocked_split`); with several logs, it is run
   once per log leaving that log out, and scored on it. The parameters written are those of a
   search over all the data, *unless* the held-out error of the searched parameters is worse than
   the starting values' (on the held-out blocks / logs, or on a ``--validate`` log): then the
   starting values are kept, and :attr:`MethodTuning.reason` says why. Every parameter that ends on
   its box is flagged (:attr:`MethodTuning.at_bound`).
4. The recommended method is the one with the lowest held-out RMS (the ``--validate`` logs' when
   given, else the blocked / leave-one-log-out score), with one exception: without a ``--validate``
   log (time blocks of one log, or leave-one-log-out over logs that may share one kind of motion),
   ``model`` is recommended unless another method at least halves its held-out error
   (:data:`PREFER_MODEL`, :func:`recommend`). Blocks of one motion cannot
   show how a method does on another motion; ``model`` carries the rig's physics (lag, lever arm,
   gyro lag and rail), while the delay-only methods compensate the group delay, which holds only in
   the band the tuning motion excites (``studies/tune_motions.py``: tuned on a swing, ``paper`` won
   the swing's held-out blocks by 20 % and was 6x worse than ``model`` on a fast run).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, Mapping, Sequence

import numpy as np

from tiltlog.errors import ParamsError
from tiltlog.filters import METHODS, params_used
from tiltlog.log import Log
from tiltlog.metrics import DEFAULT_SKIP_S
from tiltlog.paramset import Identified, ParamSet
from tiltlog.tune_score import blocked_split, mean_rms, whole_log
from tiltlog.tune_search import BOX_DECADES, REGULARISATION, SEARCH_SPACE, SearchResult, search
from tiltlog.tune_start import (StartingValues, cli_default_start, identify_for_tuning, method_start,
                                paper_default_table, starting_params)

__all__ = ["MethodTuning", "TuneResult", "tune_method", "tune", "one_motion_advice", "recommend", "PREFER_MODEL",
           # the starting values (tune_start) and the search (tune_search), the steps this module judges:
           "StartingValues", "starting_params", "identify_for_tuning", "method_start", "paper_default_table",
           "SearchResult", "search", "SEARCH_SPACE", "REGULARISATION", "BOX_DECADES"]

#: With one tuning log and no --validate log, another method must reach this fraction of
#: ``model``'s held-out RMS to be recommended over it.
PREFER_MODEL = 0.5


@dataclass(frozen=True)
class MethodTuning:
    """One method: start, searched and chosen parameters (rate-free tables), fitted and held-out RMS.

    ``rms_*`` are on the data the search fitted (all tuning data); ``held_out_*`` are on data the
    search did not see (``held_out_how``); ``validate_*`` per ``--validate`` log. ``kept_start``:
    the searched parameters were worse held out than the start, so the start is what ``chosen`` is.
    """

    method: str
    start: Mapping[str, float]
    tuned: Mapping[str, float]
    rms_start_deg: float
    rms_tuned_deg: float
    held_out_start_deg: float
    held_out_tuned_deg: float
    held_out_how: str
    at_bound: tuple[str, ...]
    evaluations: int
    validate_start_deg: tuple[float, ...] = ()
    validate_tuned_deg: tuple[float, ...] = ()
    kept_start: bool = False
    reason: str = ""
    start_from: str = "data"   # "data": tune_start's data-driven values; "defaults": the CLI defaults (data worse)
    start_note: str = ""       # why it started from the defaults (empty: from the data)

    @property
    def chosen(self) -> Mapping[str, float]:
        """The parameters written to the params file."""
        return self.start if self.kept_start else self.tuned

    @property
    def held_out_rms_deg(self) -> tuple[float, ...]:
        """RMS of the chosen parameters on each ``--validate`` log."""
        return self.validate_start_deg if self.kept_start else self.validate_tuned_deg

    @property
    def held_out_mean_deg(self) -> float:
        """Mean RMS of the chosen parameters over the ``--validate`` logs (NaN without any)."""
        v = self.held_out_rms_deg
        return float(np.mean(v)) if v else math.nan

    @property
    def held_out_chosen_deg(self) -> float:
        """Blocked / leave-one-log-out held-out RMS of the chosen parameters."""
        return self.held_out_start_deg if self.kept_start else self.held_out_tuned_deg

    @property
    def score_deg(self) -> float:
        """What the recommendation uses: mean RMS on the --validate logs, else the held-out RMS."""
        v = self.held_out_rms_deg
        return float(np.mean(v)) if v else self.held_out_chosen_deg


@dataclass(frozen=True, eq=False)
class TuneResult:
    """Everything ``tune`` found; :meth:`paramset` is what ``-o params.toml`` writes."""

    identified: Identified
    start: StartingValues
    methods: Mapping[str, MethodTuning]
    recommended: str
    paper_default_rms_deg: float
    paper_default_held_out_deg: tuple[float, ...] = ()
    untuned: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    rate_hz: float = math.nan
    recommend_reason: str = ""
    advice: str = ""

    def paramset(self) -> ParamSet:
        tables = {m: _used(m, t.chosen) for m, t in self.methods.items()}
        tables.update({m: _used(m, p) for m, p in self.untuned.items()})
        notes = {}
        for m, t in self.methods.items():
            n = {}
            if t.at_bound:
                n["at_bound"] = ", ".join(t.at_bound)
            text = "; ".join(x for x in (t.start_note, t.reason) if x)
            if text:
                n["note"] = text
            if n:
                notes[m] = n
        ident = self.identified
        return ParamSet(identified=ident, methods=tables, recommended=self.recommended, notes=notes)


def _used(method: str, table: Mapping[str, float]) -> dict:
    """The keys of a rate-free table that ``method`` uses (what its params-file table holds)."""
    names = {{"delay_samples": "delay_s", "q_angle_deg2": "q_angle_deg2_per_s",
              "q_bias_dps2": "q_bias_dps2_per_s"}.get(k, k) for k in params_used(method)}
    return {k: v for k, v in table.items() if k in names}


def tune_method(method: str, logs: Log | Sequence[Log], identified: Identified, start: Mapping[str, float], *,
                validate: Sequence[Log] = (), skip_s: float = DEFAULT_SKIP_S) -> MethodTuning:
    """Search ``method`` on ``logs``, judge it held out, and keep the start when the search does not hold."""
    if method not in SEARCH_SPACE:
        raise ParamsError(f"method {method!r} has no parameters to tune")
    logs = [logs] if isinstance(logs, Log) else list(logs)
    if any(lg.encoder_deg is None for lg in logs):
        raise ParamsError("tuning needs an encoder in the log to measure errors against")
    wholes = [whole_log(i, lg, skip_s) for i, lg in enumerate(logs)]
    if len(logs) == 1:
        fit, held = blocked_split(0, logs[0], skip_s)
        folds = [([fit], [held])]
        how = "alternate time blocks of the tuning log, fitted on the others"
    else:
        folds = [([w for w in wholes if w.log != i], [wholes[i]]) for i in range(len(logs))]
        how = "leave-one-log-out over the tuning logs"
    held_t, held_s, evals = [], [], 0
    warm = None
    names = SEARCH_SPACE[method]
    for fit_pieces, held_pieces in folds:
        # later folds start where the first ended: they fit nearly the same data
        r = search(method, logs, fit_pieces, identified, start, x_from=warm,
                   max_evals=None if warm is None else 20 * len(names))
        evals += r.evaluations
        warm = r.table
        held_t.append(mean_rms(method, logs, held_pieces, r.table, identified))
        held_s.append(mean_rms(method, logs, held_pieces, start, identified))
    final = search(method, logs, wholes, identified, start, x_from=warm, max_evals=15 * len(names))
    evals += final.evaluations
    ho_t, ho_s = float(np.mean(held_t)), float(np.mean(held_s))
    val_t = tuple(mean_rms(method, [v], [whole_log(0, v, skip_s)], final.table, identified) for v in validate)
    val_s = tuple(mean_rms(method, [v], [whole_log(0, v, skip_s)], start, identified) for v in validate)
    reasons = []
    if ho_t > ho_s:
        reasons.append(f"searched parameters held out {ho_t:.3f} deg RMS > starting values {ho_s:.3f} deg "
                       f"({how})")
    if validate and np.mean(val_t) > np.mean(val_s):
        reasons.append(f"on the --validate logs {np.mean(val_t):.3f} deg RMS > starting values {np.mean(val_s):.3f} deg")
    kept = bool(reasons)
    reason = ("kept the starting values: " + "; ".join(reasons)) if kept else ""
    if final.at_bound:
        bound = "searched parameters ended on their bound: " + ", ".join(final.at_bound)
        reason = f"{reason}; {bound}" if reason else bound
    return MethodTuning(method, dict(start), final.table, final.rms_start_deg, final.rms_deg, ho_s, ho_t, how,
                        final.at_bound, evals, val_s, val_t, kept, reason)


def tune(
    logs: Log | Sequence[Log],
    identified: Identified,
    *,
    methods: Sequence[str] = tuple(SEARCH_SPACE),
    validate: Sequence[Log] = (),
    skip_s: float = DEFAULT_SKIP_S,
    progress: Callable[[str], None] | None = None,
) -> TuneResult:
    """Tune ``methods`` on ``logs`` (one or several of one rig); measure them held out; recommend one."""
    logs = [logs] if isinstance(logs, Log) else list(logs)
    if not logs:
        raise ParamsError("tune needs at least one log")
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise ParamsError(f"unknown method(s) {bad}; choose from {list(METHODS)}")
    if any(v.encoder_deg is None for v in validate):
        raise ParamsError("a --validate log needs an encoder to measure errors against")
    start = starting_params(logs, identified)
    results, untuned = {}, {}
    wholes = [whole_log(i, lg, skip_s) for i, lg in enumerate(logs)]
    for m in methods:
        s = method_start(start, m, logs[0], identified)
        if m not in SEARCH_SPACE:
            untuned[m] = s
            continue
        if progress:
            progress(f"tuning {m} ({', '.join(SEARCH_SPACE[m])})")
        # the data-driven start must not be worse than the CLI defaults on the logs it comes from
        d = cli_default_start(m, logs[0], identified)
        rs, rd = mean_rms(m, logs, wholes, s, identified), mean_rms(m, logs, wholes, d, identified)
        r = tune_method(m, logs, identified, d if rd < rs else s, validate=validate, skip_s=skip_s)
        if rd < rs:
            r = replace(r, start_from="defaults",
                        start_note=f"started from the CLI defaults: the data-driven start gave {rs:.4g} deg RMS on the "
                                   f"tuning log(s) against {rd:.4g} deg for the defaults")
        results[m] = r
    if not results:
        raise ParamsError("nothing to tune: choose some of " + ", ".join(SEARCH_SPACE))
    recommended, why = recommend(results, n_logs=len(logs), validated=bool(validate))
    pd = paper_default_table(logs[0], identified)
    pd_rms = mean_rms("paper", logs, [whole_log(i, lg, skip_s) for i, lg in enumerate(logs)], pd, identified)
    pd_held = tuple(mean_rms("paper", [v], [whole_log(0, v, skip_s)], pd, identified) for v in validate)
    return TuneResult(identified, start, results, recommended, pd_rms, pd_held, untuned, logs[0].sample_rate_hz,
                      why, one_motion_advice(logs, validate, identified))


def one_motion_advice(logs: Sequence[Log], validate: Sequence[Log], identified: Identified) -> str:
    """What to record and tune next when ``logs`` is a single run without a ``--validate`` log ("" otherwise).

    Time blocks of one run share its motion: they cannot show how the parameters do on another
    motion, and the sensor model is only known in the band that run excites. On the held-out
    study (``studies/RESULTS_heldout.md``), parameters tuned on several motions together held
    better on a motion left out than those tuned on one.
    """
    if len(logs) != 1 or validate:
        return ""
    band = identified.figures.get("excited_band_hz")
    where = ""
    if isinstance(band, (list, tuple)) and len(band) == 2 and all(isinstance(b, (int, float)) for b in band):
        where = f", exciting {band[0]:.2g}-{band[1]:.2g} Hz"
    return (f"tuned on one run{where}: held out only on its own time blocks, so nothing here shows how these "
            "parameters hold on another motion; record runs of other motions (slow, swing, fast) and tune "
            "them together (tiltlog tune A B C), or hold one out with --validate")


def recommend(results: Mapping[str, MethodTuning], *, n_logs: int, validated: bool) -> tuple[str, str]:
    """The recommended method and why (rule 4 of the module docstring).

    Without a ``--validate`` log, ``model`` is kept unless another method at least halves its
    held-out error (:data:`PREFER_MODEL`) -- with one log (time blocks of one motion) and with
    several: leave-one-log-out over logs of like motions (BROAD's three slow trials) cannot show
    the other motions either (tuned on them, ``horizon`` had the lowest leave-one-log-out RMS and
    was 1.7-4x worse than untuned ``model`` on the fast trials, ``studies/RESULTS_heldout.md``).
    """
    recommended = min(results, key=lambda m: results[m].score_deg)
    why = f"lowest {'--validate' if validated else 'held-out'} RMS, {results[recommended].score_deg:.3f} deg"
    if not validated and "model" in results and recommended != "model":
        best, mod = results[recommended].score_deg, results["model"].score_deg
        if best > PREFER_MODEL * mod:
            where = "time blocks of one log" if n_logs == 1 else f"{n_logs} logs, which may share one kind of motion"
            why = (f"held out only on {where}: {recommended} ({best:.3f} deg) does not halve "
                   f"model's {mod:.3f} deg, and model carries the rig's physics to other motions")
            recommended = "model"
    return recommended, why
