"""Parameter search over the filters: data-driven starting values, then a bounded log-scale search.

1. Starting values from the data (:func:`starting_params`): ``q_angle`` and ``q_bias`` from the
   gyro's Allan deviation (angle and rate random walk), ``A1`` from the tilt sensor's noise (rest
   segments, or the residual against the identified model driven by the encoder), ``beta`` from the
   identified bandwidth (``beta = 2 pi f_-3dB``; the paper's 1 rad/s for its 0.16 Hz sensor).
2. For each method, a bounded search (:func:`scipy.optimize.minimize`, Nelder-Mead in log10 of
   the parameters, within three decades of the start) minimising the RMS error against the encoder
   over the evaluation window, with the identified sensor model held fixed. For the delay-only
   methods, the delay N is then refined over N0-3..N0+3 samples and kept only if it lowers the RMS
   by more than 1 %.
3. :func:`tune` returns per-method results on the tuning log and on held-out logs; the
   recommended method is the one with the lowest held-out RMS (tuning RMS without held-out logs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, Mapping, Sequence

import numpy as np
from scipy import optimize

from tiltlog.errors import ParamsError
from tiltlog.filters import METHODS, FilterParams, default_params, run_method
from tiltlog.log import Log
from tiltlog.metrics import DEFAULT_SKIP_S, error_metrics, evaluation_window
from tiltlog.paramset import Identified, ParamSet, resolve_params
from tiltlog.sysid.noise import gyro_noise, tilt_noise_var

__all__ = ["StartingValues", "MethodTuning", "TuneResult", "starting_params", "tune_method", "tune", "SEARCH_SPACE"]

#: Which continuous parameters each method's search moves (methods not listed are not tunable).
SEARCH_SPACE: Mapping[str, tuple[str, ...]] = {
    "cf": ("beta_rad_s",),
    "kf": ("A1_deg2", "q_angle_deg2", "q_bias_dps2"),
    "mkf": ("A1_deg2", "q_angle_deg2", "q_bias_dps2"),
    "paper": ("beta_rad_s", "A1_deg2", "q_angle_deg2", "q_bias_dps2"),
    "horizon": ("A1_deg2", "q_angle_deg2", "q_bias_dps2"),
    "model": ("A1_deg2", "q_angle_deg2", "q_bias_dps2"),
}
_DELAY_METHODS = ("cf", "mkf", "paper", "horizon")
_DECADES = 3.0


@dataclass(frozen=True)
class StartingValues:
    """Data-driven starting values and where each came from."""

    params: FilterParams
    sources: Mapping[str, str]


@dataclass(frozen=True)
class MethodTuning:
    """One method's search: start, result, RMS before and after, evaluations, held-out RMS."""

    method: str
    start: FilterParams
    tuned: FilterParams
    rms_start_deg: float
    rms_tuned_deg: float
    evaluations: int
    held_out_rms_deg: tuple[float, ...] = ()

    @property
    def held_out_mean_deg(self) -> float:
        return float(np.mean(self.held_out_rms_deg)) if self.held_out_rms_deg else math.nan

    @property
    def score_deg(self) -> float:
        """The figure the recommendation uses: held-out mean RMS, else the tuning RMS."""
        return self.held_out_mean_deg if self.held_out_rms_deg else self.rms_tuned_deg


@dataclass(frozen=True, eq=False)
class TuneResult:
    """Everything ``tune`` found; :meth:`paramset` is what ``-o params.toml`` writes."""

    identified: Identified
    start: StartingValues
    methods: Mapping[str, MethodTuning]
    recommended: str
    paper_default_rms_deg: float
    paper_default_held_out_deg: tuple[float, ...] = ()
    untuned: Mapping[str, FilterParams] = field(default_factory=dict)

    def paramset(self) -> ParamSet:
        tables = {}
        for m, t in self.methods.items():
            tables[m] = _table(t.tuned, m)
        for m, p in self.untuned.items():
            tables[m] = _table(p, m)
        return ParamSet(identified=self.identified, methods=tables, recommended=self.recommended)


def _table(p: FilterParams, method: str) -> dict:
    d = p.to_dict()
    keep = set(SEARCH_SPACE.get(method, ())) | {"delay_samples", "A2_deg2", "p0_bias_dps2", "gyro_lag_s", "gyro_range_dps",
                                                 "gyro_scale"}
    if method in ("cf", "paper"):
        keep.add("beta_rad_s")
    return {k: v for k, v in d.items() if k in keep}


def starting_params(log: Log, identified: Identified) -> StartingValues:
    """Starting values of every parameter from the data (see the module docstring)."""
    base = default_params(log, identified.sensor, delay_samples=identified.group_delay_samples(log.sample_rate_hz))
    d = base.to_dict()
    sources = {k: "default" for k in d}
    dt = log.dt_s
    allan = gyro_noise(log)
    if math.isfinite(allan.arw_dps_rt_hz) and allan.arw_dps_rt_hz > 0:
        d["q_angle_deg2"] = allan.q_angle_deg2(dt)
        sources["q_angle_deg2"] = f"Allan deviation ({allan.source}): N = {allan.arw_dps_rt_hz:.3g} deg/s/sqrt(Hz)"
    if math.isfinite(allan.rrw_dps_rt_s) and allan.rrw_dps_rt_s > 0:
        d["q_bias_dps2"] = allan.q_bias_dps2(dt)
        sources["q_bias_dps2"] = f"Allan deviation ({allan.source}): K = {allan.rrw_dps_rt_s:.3g} deg/s/sqrt(s)"
    var, how = tilt_noise_var(log, identified.sensor)
    if math.isfinite(var) and var > 0:
        d["A1_deg2"] = var
        sources["A1_deg2"] = f"tilt noise ({how}): {math.sqrt(var):.3g} deg rms"
    bw = identified.sensor.bandwidth_hz
    if math.isfinite(bw) and bw > 0:
        d["beta_rad_s"] = float(np.clip(2 * math.pi * bw, 0.05, 50.0))
        sources["beta_rad_s"] = f"identified bandwidth {bw:.3g} Hz"
    sources["delay_samples"] = "identified group delay"
    return StartingValues(FilterParams.from_dict(d), sources)


def _rms(method: str, log: Log, params: FilterParams, identified: Identified, window) -> float:
    est = run_method(method, log, params, identified.sensor)
    e = error_metrics(est.theta_deg, log.encoder_deg, window).rms_deg
    return e if math.isfinite(e) else 1e9


def tune_method(
    method: str,
    log: Log,
    identified: Identified,
    start: FilterParams,
    *,
    skip_s: float = DEFAULT_SKIP_S,
    max_evals: int | None = None,
) -> MethodTuning:
    """Search ``method``'s parameters on ``log`` (which must have an encoder) from ``start``."""
    if method not in SEARCH_SPACE:
        raise ParamsError(f"method {method!r} has no parameters to tune")
    if log.encoder_deg is None:
        raise ParamsError("tuning needs an encoder in the log to measure errors against")
    window = evaluation_window(log.n_samples, log.sample_rate_hz, skip_s)
    names = SEARCH_SPACE[method]
    x0 = np.log10([getattr(start, n) for n in names])
    bounds = [(v - _DECADES, v + _DECADES) for v in x0]
    evals = 0

    def params_at(x) -> FilterParams:
        return replace(start, **{n: float(10.0**v) for n, v in zip(names, x)})

    def cost(x) -> float:
        nonlocal evals
        evals += 1
        return _rms(method, log, params_at(np.clip(x, [b[0] for b in bounds], [b[1] for b in bounds])), identified, window)

    rms0 = cost(x0)
    res = optimize.minimize(
        cost, x0, method="Nelder-Mead", bounds=bounds,
        options={"maxfev": max_evals or 60 * len(names), "xatol": 0.02, "fatol": 1e-4, "initial_simplex": _simplex(x0)},
    )
    best, best_rms = (params_at(res.x), float(res.fun)) if res.fun < rms0 else (start, rms0)
    if method in _DELAY_METHODS:
        n0 = best.delay_samples
        for n in range(max(0, n0 - 3), n0 + 4):
            if n == n0:
                continue
            cand = replace(best, delay_samples=n)
            r = _rms(method, log, cand, identified, window)
            evals += 1
            if r < best_rms * 0.99:
                best, best_rms = cand, r
    return MethodTuning(method, start, best, rms0, best_rms, evals)


def _method_start(start: StartingValues, method: str, log: Log, identified: Identified) -> FilterParams:
    """``start`` plus what ``method`` runs with by default beyond the shared values.

    That is the gyro's lag and clipping level: :func:`~tiltlog.paramset.resolve_params` gives
    ``model`` the identified ones and the paper's methods none. A search that started without them
    would tune ``model`` around a 10 ms-late (or clipped) gyro, with A1 and q_angle pushed to
    trusting the tilt.
    """
    r = resolve_params(method, log, identified)
    return replace(start.params, gyro_lag_s=r.gyro_lag_s, gyro_range_dps=r.gyro_range_dps, gyro_scale=r.gyro_scale)


def _simplex(x0: np.ndarray) -> np.ndarray:
    # Steps of half a decade: the cost is flat at finer scales.
    s = [x0]
    for i in range(x0.size):
        x = x0.copy()
        x[i] += 0.5
        s.append(x)
    return np.array(s)


def tune(
    log: Log,
    identified: Identified,
    *,
    methods: Sequence[str] = tuple(SEARCH_SPACE),
    validate: Sequence[Log] = (),
    skip_s: float = DEFAULT_SKIP_S,
    progress: Callable[[str], None] | None = None,
) -> TuneResult:
    """Tune ``methods`` on ``log``; measure them on the held-out ``validate`` logs; recommend one."""
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise ParamsError(f"unknown method(s) {bad}; choose from {list(METHODS)}")
    start = starting_params(log, identified)
    results = {}
    untuned = {}
    for m in methods:
        if m not in SEARCH_SPACE:
            untuned[m] = _method_start(start, m, log, identified)
            continue
        if progress:
            progress(f"tuning {m} ({', '.join(SEARCH_SPACE[m])})")
        t = tune_method(m, log, identified, _method_start(start, m, log, identified), skip_s=skip_s)
        held = tuple(_held_out(m, v, t.tuned, identified, skip_s) for v in validate)
        results[m] = replace(t, held_out_rms_deg=held)
    if not results:
        raise ParamsError("nothing to tune: choose some of " + ", ".join(SEARCH_SPACE))
    recommended = min(results, key=lambda m: results[m].score_deg)
    window = evaluation_window(log.n_samples, log.sample_rate_hz, skip_s)
    paper_default = default_params(log, identified.sensor, delay_samples=identified.group_delay_samples(log.sample_rate_hz))
    pd_rms = _rms("paper", log, paper_default, identified, window)
    pd_held = tuple(
        _held_out("paper", v, default_params(v, identified.sensor, delay_samples=identified.group_delay_samples(v.sample_rate_hz)), identified, skip_s)
        for v in validate
    )
    return TuneResult(identified, start, results, recommended, pd_rms, pd_held, untuned)


def params_rate(identified: Identified) -> float:
    """The base rate the identification (and so the tuned per-sample parameters) belongs to."""
    return float(identified.figures.get("sample_rate_hz", math.nan))


def _held_out(method: str, log: Log, params: FilterParams, identified: Identified, skip_s: float) -> float:
    if log.encoder_deg is None:
        raise ParamsError("a --validate log needs an encoder to measure errors against")
    # Tuned delays and per-sample noises are in samples of the tuning log's rate.
    if abs(log.sample_rate_hz - params_rate(identified)) > 0.01 * log.sample_rate_hz:
        raise ParamsError(
            f"a --validate log runs at {log.sample_rate_hz:g} Hz but the tuning log at {params_rate(identified):g} Hz; "
            "load both at one base rate (--rate)"
        )
    window = evaluation_window(log.n_samples, log.sample_rate_hz, skip_s)
    return _rms(method, log, params, identified, window)
