"""One resolution: what a params file, a log's evidence and the flags mean together (STYLE lesson 17).

:func:`resolve_filter` turns (method, params file, log, flags) into the filter that runs -- the
method, its :class:`~tiltlog.filters.FilterParams`, the sensor model, the gyro's rail / lag / scale,
the rate -- and says where every value came from (:class:`Origin`: ``default``, ``identified``,
``tuned``, ``flag`` or ``log``, this log's evidence). ``fuse``, ``report``, ``check``, ``tune``
(its held-out and ``--validate`` scores), ``export`` and the Python API all call it, so for the same
log, file and method they run the same filter.

Layers, lowest to highest precedence:

1. the CLI defaults (:func:`tiltlog.filters.default_params` at the rate);
2. an identification -- the file's ``[identified]`` or this log's own: the delay-only methods'
   ``delay_samples`` (the group delay), and for ``model`` the sensor model with the gyro's lag,
   rail and scale;
3. the file's method table (what ``tune`` found: rate-free, turned into per-sample values at the rate);
4. this log's evidence: its rate, and its gyro rail when it clips (for ``model``, and for any method
   whose table gives a rail: a file never switches off what the log shows);
5. the flags (``--delay``, ``--beta``, ``--gyro-range``, ``export --rate``, ...).

**Which of the file's values run on a log with an encoder** (``choose=True``, the default). The
log's encoder is evidence that none of the candidates has seen, so each candidate is run on it and
scored over the evaluation window; the lowest RMS runs, the file's tuned values on a tie:

* ``tuned``: the file's sensor model and its tuned table (the file as it is);
* ``tuned_log_model``: the log's own sensor model with the file's tuned table, when
  :func:`tiltlog.sensor_choice.choose_sensor` finds the log's own model predicts its tilt better
  (held out on its time blocks) or agrees with the file's -- the tuned noises are never swapped for
  starting values;
* ``defaults``: the untuned CLI defaults on the log's own identification (what ``report`` without
  ``--params`` runs).

:attr:`ResolvedFilter.reason` says which won and by how much. Without an encoder (the log a
firmware runs on), or with ``choose=False`` (``tune`` scoring its own tables), the file runs as it is.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Mapping

from tiltlog.errors import NotIdentifiable, ParamsError
from tiltlog.filters import METHODS, REGISTRY, Estimate, FilterParams, default_params, params_used, run_method
from tiltlog.log import Log
from tiltlog.metrics import DEFAULT_SKIP_S, Window, error_metrics, evaluation_window
from tiltlog.paramset import Identified, ParamSet, params_from_table

__all__ = ["SOURCES", "CANDIDATES", "RATE_MISMATCH", "Origin", "Candidate", "LogEvidence", "ResolvedFilter",
           "log_evidence", "resolve_filter", "rate_mismatch"]

#: Where a resolved value can come from.
SOURCES = ("default", "identified", "tuned", "flag", "log")
#: The candidates a log's encoder decides between (see the module docstring), in order of preference on a tie.
CANDIDATES = ("tuned", "tuned_log_model", "defaults")
#: ``fuse --params`` warns when the log's rate and the file's differ by more than this fraction.
RATE_MISMATCH = 1e-3
_FIELDS = tuple(f.name for f in dataclasses.fields(FilterParams))


@dataclass(frozen=True)
class Origin:
    """Where one resolved value came from: ``source`` (one of :data:`SOURCES`) and ``detail`` (words)."""

    source: str
    detail: str

    def to_dict(self) -> dict:
        return {"source": self.source, "detail": self.detail}


@dataclass(frozen=True)
class Candidate:
    """One parameter set scored on the log's encoder: ``name`` (:data:`CANDIDATES`), RMS over the window."""

    name: str
    rms_deg: float

    def to_dict(self) -> dict:
        return {"name": self.name, "rms_deg": float(self.rms_deg) if math.isfinite(self.rms_deg) else None}


@dataclass(frozen=True, eq=False)
class LogEvidence:
    """What one log shows, gathered once for every method resolved on it (:func:`log_evidence`).

    Attributes
    ----------
    log : Log or None
        The log (None: ``export`` without ``--log``, only a rate).
    sample_rate_hz : float
        The rate the filters run at.
    rate_origin : Origin
        Where the rate came from (``log``, ``flag`` or ``identified``: the file's).
    identification : Identification or None
        The log identified by itself (None: not needed, no encoder and not needed, or refused).
    identify_error : str or None
        Why the log could not be identified.
    sensor_choice : SensorChoice or None
        With a params file's ``[identified]`` and this log's own identification: which model predicts
        the log's tilt better held out (:func:`tiltlog.sensor_choice.choose_sensor`).
    window : Window or None
        The evaluation window the candidates are scored on (None without an encoder).
    """

    log: Log | None
    sample_rate_hz: float
    rate_origin: Origin
    identification: object | None = None
    identify_error: str | None = None
    sensor_choice: object | None = None
    window: Window | None = None

    @property
    def own(self) -> Identified | None:
        """The log's own identification as the filters read it (None when it has none)."""
        return self.identification.summary() if self.identification is not None else None

    @property
    def gyro_saturation_dps(self) -> float | None:
        """The rail the log's gyro clips at (None when it does not clip, or without a log)."""
        seen = getattr(self.log, "gyro_saturation_dps", None)
        return float(seen) if seen is not None and math.isfinite(seen) and seen > 0 else None


@dataclass(frozen=True, eq=False)
class ResolvedFilter:
    """The filter that runs: method, parameters, sensor model, rate, and where each value came from.

    Attributes
    ----------
    method : str
    params : FilterParams
        Per-sample values at ``sample_rate_hz``.
    identified : Identified or None
        The identification it runs with (its ``sensor`` is what ``model`` uses); None: none known.
    sample_rate_hz : float
    origins : Mapping[str, Origin]
        Per used :class:`FilterParams` field (:func:`tiltlog.filters.params_used`), plus
        ``sample_rate_hz`` and, when an identification is used, ``sensor``.
    ran : str
        The candidate that runs (:data:`CANDIDATES`).
    reason : str
        One sentence: why this one (with the candidates' RMS when they were scored).
    candidates : tuple of Candidate
        The candidates scored on the log's encoder (empty when none were).
    sensor_choice : SensorChoice or None
        The held-out comparison of the file's sensor model and the log's own.
    estimate : Estimate or None
        The winner's estimate when the candidates were run (saves running it again).
    """

    method: str
    params: FilterParams
    identified: Identified | None
    sample_rate_hz: float
    origins: Mapping[str, Origin]
    ran: str = "tuned"
    reason: str = ""
    candidates: tuple[Candidate, ...] = ()
    sensor_choice: object | None = None
    estimate: Estimate | None = field(default=None, repr=False)

    @property
    def sensor(self):
        """The sensor model ``model`` runs with (None when none is known)."""
        return self.identified.sensor if self.identified is not None else None

    def value(self, key: str):
        """The resolved value of ``key`` (a FilterParams field, ``sample_rate_hz`` or ``sensor``)."""
        if key == "sample_rate_hz":
            return self.sample_rate_hz
        if key == "sensor":
            return self.sensor.to_dict() if self.sensor is not None else None
        return getattr(self.params, key)

    def to_dict(self) -> dict:
        """The ``filter`` entry of ``metrics.json`` / ``fuse --json``: what ran and where each value came from."""
        def num(v):
            if isinstance(v, float):
                return v if math.isfinite(v) else (None if math.isnan(v) else ("inf" if v > 0 else "-inf"))
            return v

        return {"method": self.method, "ran": self.ran, "reason": self.reason,
                "candidates": [c.to_dict() for c in self.candidates],
                "provenance": {k: {"value": num(self.value(k)), **o.to_dict()} for k, o in self.origins.items()}}


def rate_mismatch(paramset: ParamSet | None, sample_rate_hz: float) -> str | None:
    """A warning when ``sample_rate_hz`` differs from the file's ``[identified] sample_rate_hz`` by > 0.1 %."""
    if paramset is None or paramset.identified is None:
        return None
    file_hz = paramset.identified.sample_rate_hz
    if not (math.isfinite(file_hz) and file_hz > 0) or abs(sample_rate_hz / file_hz - 1.0) <= RATE_MISMATCH:
        return None
    return (f"the log's rate {sample_rate_hz:.6g} Hz differs from {paramset.source or 'the params file'}'s "
            f"{file_hz:.6g} Hz by {100 * abs(sample_rate_hz / file_hz - 1.0):.2g} %: the per-sample values are "
            "computed for the log's rate (export --rate takes the MCU's)")


def log_evidence(log: Log | None, paramset: ParamSet | None = None, *, identify: bool | None = None,
                 skip_s: float = DEFAULT_SKIP_S, sample_rate_hz: float | None = None) -> LogEvidence:
    """Gather what ``log`` shows, once, for :func:`resolve_filter`.

    Parameters
    ----------
    log : Log or None
        The log (None: only a rate, for ``export`` without ``--log``).
    paramset : ParamSet, optional
        The params file (its ``[identified]`` rate is the rate without a log or flag).
    identify : bool or None
        Identify the log by itself: True always (``report``), False never; None (``fuse``): when a
        params file's ``[identified]`` is to be weighed on a log with an encoder, else never here
        (:func:`resolve_filter` identifies when a method needs it).
    skip_s : float
        Warm-up left out of the candidates' scores.
    sample_rate_hz : float, optional
        A rate flag (``export --rate``): it wins over the log's and the file's.

    Raises
    ------
    ParamsError
        No rate at all (no log, no flag, no ``[identified] sample_rate_hz``), or a log too short for the window.
    """
    if sample_rate_hz is not None:
        if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 0):
            raise ParamsError(f"the rate must be a positive number of Hz, got {sample_rate_hz!r}")
        rate, origin = float(sample_rate_hz), Origin("flag", f"--rate {sample_rate_hz:g} Hz")
    elif log is not None:
        rate, origin = float(log.sample_rate_hz), Origin("log", f"this log's base rate {log.sample_rate_hz:.9g} Hz")
    else:
        file_hz = paramset.identified.sample_rate_hz if paramset is not None and paramset.identified is not None \
            else math.nan
        if not (math.isfinite(file_hz) and file_hz > 0):
            raise ParamsError(f"{(paramset.source if paramset is not None else '') or 'params'}: no sample rate to "
                              "bake in ([identified] sample_rate_hz); give --rate HZ or --log LOG, or run "
                              "`tiltlog identify LOG -o params.toml` first")
        rate = float(file_hz)
        origin = Origin("identified", f"[identified] sample_rate_hz of {paramset.source or 'the params file'}")
    if log is None:
        return LogEvidence(None, rate, origin)
    window = None
    if log.has_encoder:
        try:
            window = evaluation_window(log.n_samples, log.sample_rate_hz, skip_s)
        except ValueError as exc:
            raise ParamsError(str(exc)) from None
    weigh = paramset is not None and log.has_encoder
    if identify is None:
        identify = weigh
    ident = err = choice = None
    if identify:
        ident, err = _identify(log)
    if weigh and identify and paramset.identified is not None:
        from tiltlog.sensor_choice import choose_sensor

        choice = choose_sensor(log, paramset, ident, err)
    return LogEvidence(log, rate, origin, ident, err, choice, window)


def _identify(log: Log):
    from tiltlog.sysid.identify import identify

    try:
        return identify(log), None
    except NotIdentifiable as exc:
        return None, str(exc)


def _grid(rate_hz: float):
    """A stand-in for a log where only the rate is read (:func:`default_params`)."""
    return _Grid(rate_hz)


@dataclass(frozen=True)
class _Grid:
    sample_rate_hz: float

    @property
    def dt_s(self) -> float:
        return 1.0 / self.sample_rate_hz


def _layers(method: str, ev: LogEvidence, identified: Identified | None, id_origin: str | None,
            table: Mapping | None, table_origin: str, flags: Mapping) -> tuple[FilterParams, dict]:
    """Merge the layers of the module docstring; the parameters and each used value's origin."""
    rate = ev.sample_rate_hz
    delay = identified.group_delay_samples(rate) if identified is not None else None
    base = default_params(_grid(rate), identified.sensor if identified is not None else None, delay_samples=delay)
    merged = base.to_dict()
    org = {k: Origin("default", f"tiltlog default at {rate:.9g} Hz") for k in _FIELDS}
    if identified is not None:
        org["delay_samples"] = Origin("identified", f"group delay {1e3 * identified.group_delay_s:.6g} ms of "
                                                    f"{id_origin} at {rate:.9g} Hz")
        if method == "model":
            merged["gyro_lag_s"] = identified.gyro_lag_s
            merged["gyro_range_dps"] = identified.gyro_range_dps
            merged["gyro_scale"] = identified.gyro_scale
            org["gyro_lag_s"] = Origin("identified", f"gyro lag of {id_origin}")
            org["gyro_range_dps"] = Origin("identified", f"gyro rail of {id_origin}"
                                           + ("" if math.isfinite(identified.gyro_range_dps) else " (none seen)"))
            org["gyro_scale"] = Origin("identified", f"gyro scale of {id_origin}"
                                       + (" (1: 1 inside its 90 % interval, or not measured)"
                                          if identified.gyro_scale == 1.0 else " (1 outside its 90 % interval)"))
    if table:
        for k, v in params_from_table(table, rate).items():
            merged[k] = v
            org[k] = Origin("tuned", table_origin)
    seen = ev.gyro_saturation_dps
    if seen is not None and (method == "model" or math.isfinite(merged["gyro_range_dps"])):
        merged["gyro_range_dps"] = seen
        org["gyro_range_dps"] = Origin("log", f"this log's gyro clips at {seen:.6g} deg/s")
    for k, v in flags.items():
        if v is not None:
            merged[k] = v
            org[k] = Origin("flag", "given")
    params = FilterParams.from_dict(merged)
    used = {k: org[k] for k in params_used(method)}
    return params, used


def _checked_flags(method: str, flags: Mapping | None) -> dict:
    given = {k: v for k, v in (flags or {}).items() if v is not None}
    unknown = sorted(set(given) - set(_FIELDS))
    if unknown:
        raise ParamsError(f"unknown parameter(s) {', '.join(unknown)}; parameters are {', '.join(sorted(_FIELDS))}")
    return given


def resolve_filter(method: str, log: Log | LogEvidence | None = None, paramset: ParamSet | None = None,
                   flags: Mapping[str, float | None] | None = None, *, choose: bool = True,
                   skip_s: float = DEFAULT_SKIP_S) -> ResolvedFilter:
    """The filter ``method`` runs as on ``log`` with ``paramset`` and ``flags`` (see the module docstring).

    Parameters
    ----------
    method : str
        One of :data:`tiltlog.filters.METHODS`.
    log : Log, LogEvidence or None
        The log, or its evidence gathered once (:func:`log_evidence`, for several methods); None:
        only the file's rate (``export`` without ``--log``).
    paramset : ParamSet, optional
        The params file.
    flags : Mapping, optional
        FilterParams fields given explicitly (None values: not given). They win over everything.
    choose : bool
        Let the log's encoder decide between the tuned file and the defaults (see the module docstring);
        False: the file as it is.
    skip_s : float
        Warm-up left out of the candidates' scores (when ``log`` is a Log).

    Returns
    -------
    ResolvedFilter

    Raises
    ------
    ParamsError
        An unknown method or parameter, or ``model`` without any identification.
    """
    if method not in METHODS:
        raise ParamsError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    flags = _checked_flags(method, flags)
    ev = log if isinstance(log, LogEvidence) else log_evidence(log, paramset, skip_s=skip_s)
    src = (paramset.source if paramset is not None else "") or "the params file"
    file_id = paramset.identified if paramset is not None else None
    table = dict(paramset.methods.get(method, {})) if paramset is not None else {}
    needs_id = REGISTRY[method].needs_sensor or (method in _delay_methods() and "delay_s" not in table
                                                  and "delay_samples" not in flags)
    own = ev.own
    if file_id is None and own is None and needs_id and ev.log is not None and ev.identify_error is None:
        from tiltlog.sysid.identify import identify

        # fuse without a file's [identified]: the log identified only when the method needs it (raises if it cannot be)
        ev = dataclasses.replace(ev, identification=identify(ev.log))
        own = ev.own
    if REGISTRY[method].needs_sensor and file_id is None and own is None:
        why = f": {ev.identify_error}" if ev.identify_error else ""
        raise ParamsError(f"method {method!r} needs an identified sensor model{why}")

    def build(name: str) -> ResolvedFilter:
        if name == "defaults":
            ident, how, tab = own, "this log's own identification", None
        elif name == "tuned_log_model":
            ident, how, tab = own, "this log's own identification", table
        elif file_id is not None:
            ident, how, tab = file_id, f"[identified] of {src}", table
        else:
            ident, how, tab = own, "this log's own identification", table
        params, org = _layers(method, ev, ident, how, tab, f"[{method}] of {src}", flags)
        org = {"sample_rate_hz": ev.rate_origin, **org}
        if ident is not None and (REGISTRY[method].needs_sensor or "delay_samples" in org):
            org["sensor"] = Origin("identified", how)
        return ResolvedFilter(method, params, ident, ev.sample_rate_hz, org, ran=name,
                              sensor_choice=ev.sensor_choice)

    if paramset is None or not (table or file_id is not None):
        r = build("defaults")
        return dataclasses.replace(r, reason="the CLI defaults" + (" on this log's own identification"
                                                                    if r.identified is not None else ""))
    names = ["tuned"]
    choice = ev.sensor_choice
    if choose and ev.window is not None and ev.log is not None:
        if own is not None and table and choice is not None and choice.used == "log":
            names.append("tuned_log_model")
        if own is not None or not (REGISTRY[method].needs_sensor or method in _delay_methods()):
            names.append("defaults")
    what = {"tuned": f"the tuned values of {src}" + ("" if table else f" (its [identified]; no [{method}] table)"),
            "tuned_log_model": f"the tuned values of {src} on this log's own sensor model",
            "defaults": "the untuned CLI defaults" + (" on this log's own identification" if own is not None else "")}
    if len(names) == 1:
        r = build("tuned")
        why = ("no encoder in this log to weigh them on" if ev.log is not None and ev.window is None
               else "as the file gives them" if ev.log is not None else "no log given: as the file gives them")
        return dataclasses.replace(r, reason=f"{what['tuned']}: {why}")
    built = [build(n) for n in names]
    scored = []
    for r in built:
        est = run_method(method, ev.log, r.params, r.sensor)
        rms = error_metrics(est.theta_deg, ev.log.encoder_deg, ev.window).rms_deg
        scored.append((r, est, float(rms) if math.isfinite(rms) else math.inf))
    best = min(range(len(scored)), key=lambda i: (scored[i][2], i))
    cands = tuple(Candidate(r.ran, s) for r, _, s in scored)
    win, est, rms = scored[best]
    others = "; ".join(f"{what[r.ran]} {s:.4g} deg" for r, _, s in scored if r is not win)
    reason = (f"{what[win.ran]} won on this log's encoder, which none of them was tuned on "
              f"(RMS {rms:.4g} deg; {others})")
    if choice is not None:
        reason += f"; sensor model: {choice.reason}"
    return dataclasses.replace(win, reason=reason, candidates=cands, estimate=est)


def _delay_methods() -> tuple[str, ...]:
    return tuple(n for n, m in REGISTRY.items() if m.compensates_delay)
