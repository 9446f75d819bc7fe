"""Parameter search over the filters, judged by held-out error.

1. Starting values from the data (:func:`starting_params`): ``q_angle`` and ``q_bias`` from the
   gyro's Allan deviation (angle and rate random walk), ``A1`` from the tilt sensor's noise (rest
   segments, or the residual against the identified model driven by the encoder), ``beta`` from the
   identified bandwidth (``beta = 2 pi f_-3dB``; the paper's 1 rad/s for its 0.16 Hz sensor). With
   several logs, the geometric mean of each log's values. All in rate-free units (the params file's:
   noises as densities, the delay in seconds), so logs at different rates tune together.
2. For each method a search (:func:`scipy.optimize.minimize`, Nelder-Mead in log10 of the
   parameters) of the mean RMS error against the encoder, *regularised* towards the start: the cost
   is ``rms * (1 + 0.02 * sum(decades from the start ** 2))`` inside a box of two decades for the
   noise variances and one for ``beta``. For the delay-only methods the delay is then refined over
   +-3 samples and kept only if that lowers the cost by more than 1 %.
3. The search is judged on data it did not fit: with one log, it fits alternate time blocks and
   is scored on the others (:func:`tiltlog.tune_score.blocked_split`); with several logs, it is run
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
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np
from scipy import optimize

from tiltlog.errors import ParamsError
from tiltlog.filters import DELAY_METHODS, METHODS, REGISTRY, default_params, params_used
from tiltlog.log import Log
from tiltlog.metrics import DEFAULT_SKIP_S
from tiltlog.paramset import Identified, ParamSet, resolve_params, table_from_params
from tiltlog.sysid.noise import gyro_noise, tilt_noise_var
from tiltlog.tune_score import Piece, blocked_split, mean_rms, whole_log

__all__ = ["StartingValues", "MethodTuning", "TuneResult", "starting_params", "search", "tune_method", "tune",
           "identify_for_tuning", "method_start", "one_motion_advice", "recommend", "SEARCH_SPACE", "REGULARISATION", "BOX_DECADES",
           "PREFER_MODEL"]

#: Which rate-free parameters each method's search moves (methods not listed are not tunable).
SEARCH_SPACE: Mapping[str, tuple[str, ...]] = {name: m.searched for name, m in REGISTRY.items() if m.searched}
#: Half-width of the search box around the start, decades of each parameter.
BOX_DECADES: Mapping[str, float] = {"beta_rad_s": 1.0, "A1_deg2": 2.0, "q_angle_deg2_per_s": 2.0,
                                    "q_bias_dps2_per_s": 2.0}
#: Relative cost of one decade (squared) away from the start.
REGULARISATION = 0.02
#: With one tuning log and no --validate log, another method must reach this fraction of
#: ``model``'s held-out RMS to be recommended over it.
PREFER_MODEL = 0.5
_BOUND_TOL = 0.05  # decades: closer than this to the box's edge is "on the bound"


@dataclass(frozen=True)
class StartingValues:
    """Data-driven starting values (a rate-free method table) and where each came from."""

    table: Mapping[str, float]
    sources: Mapping[str, str]


@dataclass(frozen=True)
class SearchResult:
    """One regularised search: where it ended, its cost there and at the start, the flags."""

    table: Mapping[str, float]
    rms_start_deg: float
    rms_deg: float
    at_bound: tuple[str, ...]
    evaluations: int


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
            if t.reason:
                n["note"] = t.reason
            if n:
                notes[m] = n
        ident = self.identified
        return ParamSet(identified=ident, methods=tables, recommended=self.recommended, notes=notes)


def _used(method: str, table: Mapping[str, float]) -> dict:
    """The keys of a rate-free table that ``method`` uses (what its params-file table holds)."""
    names = {{"delay_samples": "delay_s", "q_angle_deg2": "q_angle_deg2_per_s",
              "q_bias_dps2": "q_bias_dps2_per_s"}.get(k, k) for k in params_used(method)}
    return {k: v for k, v in table.items() if k in names}


def identify_for_tuning(logs: Sequence[Log]) -> Identified:
    """One identification for all tuning logs.

    ``tiltlog.sysid.identify.identify`` fits one sensor model to all of them; the gyro's rail is
    the rig's: the first clipping level seen in any of the logs.
    """
    from tiltlog.sysid.identify import identify

    ident = Identified.from_identification(identify(list(logs) if len(logs) > 1 else logs[0]))
    if not math.isfinite(ident.gyro_range_dps):
        seen = [lg.gyro_saturation_dps for lg in logs if lg.gyro_saturation_dps]
        if seen:
            ident = Identified(ident.sensor, {**ident.figures, "gyro_saturation_dps": float(seen[0])})
    return ident


def _log_start(log: Log, identified: Identified) -> tuple[dict, dict]:
    base = default_params(log, identified.sensor, delay_samples=identified.group_delay_samples(log.sample_rate_hz))
    d = base.to_dict()
    sources = {}
    allan = gyro_noise(log)
    if math.isfinite(allan.arw_dps_rt_hz) and allan.arw_dps_rt_hz > 0:
        d["q_angle_deg2"] = allan.q_angle_deg2(log.dt_s)
        sources["q_angle_deg2_per_s"] = f"Allan deviation ({allan.source}): N = {allan.arw_dps_rt_hz:.3g} deg/s/sqrt(Hz)"
    if math.isfinite(allan.rrw_dps_rt_s) and allan.rrw_dps_rt_s > 0:
        d["q_bias_dps2"] = allan.q_bias_dps2(log.dt_s)
        sources["q_bias_dps2_per_s"] = f"Allan deviation ({allan.source}): K = {allan.rrw_dps_rt_s:.3g} deg/s/sqrt(s)"
    var, how = tilt_noise_var(log, identified.sensor)
    if math.isfinite(var) and var > 0:
        d["A1_deg2"] = var
        sources["A1_deg2"] = f"tilt noise ({how}): {math.sqrt(var):.3g} deg rms"
    table = table_from_params(type(base).from_dict(d), log.sample_rate_hz)
    table["delay_s"] = identified.group_delay_s  # exact, not rounded to this log's samples
    return table, sources


def starting_params(logs: Log | Sequence[Log], identified: Identified) -> StartingValues:
    """Starting values of every parameter from the data (see the module docstring)."""
    logs = [logs] if isinstance(logs, Log) else list(logs)
    per_log = [_log_start(lg, identified) for lg in logs]
    table = dict(per_log[0][0])
    sources = {k: v for k, v in per_log[0][1].items()}
    if len(logs) > 1:
        for k in ("A1_deg2", "q_angle_deg2_per_s", "q_bias_dps2_per_s"):
            table[k] = float(np.exp(np.mean([np.log(t[k]) for t, _ in per_log])))
            if k in sources:
                sources[k] = f"geometric mean over {len(logs)} logs; first: " + sources[k]
    bw = identified.sensor.bandwidth_hz
    if math.isfinite(bw) and bw > 0:
        table["beta_rad_s"] = float(np.clip(2 * math.pi * bw, 0.05, 50.0))
        sources["beta_rad_s"] = f"identified bandwidth {bw:.3g} Hz"
    sources["delay_s"] = f"identified group delay {1e3 * identified.group_delay_s:.1f} ms"
    return StartingValues(table, sources)


def method_start(start: StartingValues, method: str, log: Log, identified: Identified) -> dict:
    """``start`` plus what ``method`` runs with by default beyond the shared values.

    That is the gyro's lag and clipping level: :func:`~tiltlog.paramset.resolve_params` gives
    ``model`` the identified ones and the paper's methods none. A search that started without them
    would tune ``model`` around a 10 ms-late (or clipped) gyro, with A1 and q_angle pushed to
    trusting the tilt.
    """
    r = resolve_params(method, log, identified)
    t = {k: v for k, v in start.table.items() if k not in ("gyro_lag_s", "gyro_range_dps", "gyro_scale")}
    t["gyro_lag_s"] = r.gyro_lag_s
    t["gyro_scale"] = r.gyro_scale
    if method == "model" and math.isfinite(identified.gyro_range_dps):
        t["gyro_range_dps"] = identified.gyro_range_dps
    return t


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
    for m in methods:
        s = method_start(start, m, logs[0], identified)
        if m not in SEARCH_SPACE:
            untuned[m] = s
            continue
        if progress:
            progress(f"tuning {m} ({', '.join(SEARCH_SPACE[m])})")
        results[m] = tune_method(m, logs, identified, s, validate=validate, skip_s=skip_s)
    if not results:
        raise ParamsError("nothing to tune: choose some of " + ", ".join(SEARCH_SPACE))
    recommended, why = recommend(results, n_logs=len(logs), validated=bool(validate))
    pd = _paper_default_table(logs[0], identified)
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


def _paper_default_table(log: Log, identified: Identified) -> dict:
    """The paper's defaults (beta 1 rad/s, A1 0.5 deg^2, data-sheet gyro noise) with the identified group delay."""
    p = default_params(log, identified.sensor, delay_samples=identified.group_delay_samples(log.sample_rate_hz))
    t = table_from_params(p, log.sample_rate_hz)
    t["delay_s"] = identified.group_delay_s
    return t

