"""One log, every method: identify (or take a params file), run the filters, measure them.

This is what ``report`` and ``check`` run per log and what ``fuse --json`` summarises; it only
takes in-memory objects (a :class:`~tiltlog.log.Log`, a :class:`~tiltlog.paramset.ParamSet`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, Mapping, Sequence

from tiltlog.errors import ParamsError
from tiltlog.filters import DELAY_METHODS, FUSED_METHODS, METHODS, REGISTRY, Estimate, FilterParams, run_method
from tiltlog.log import Log
from tiltlog.metrics import (
    DEFAULT_SKIP_S,
    BandwidthEstimate,
    BandwidthMeter,
    ErrorMetrics,
    Window,
    error_metrics,
    evaluation_window,
)
from tiltlog.paramset import Identified, ParamSet, resolve_params
from tiltlog.sensor_choice import SensorChoice, choose_sensor
from tiltlog.sysid.identification import Identification

if TYPE_CHECKING:
    import numpy as np

__all__ = ["MethodResult", "LogAnalysis", "FuseResult", "analyse", "run_one", "fuse_log", "gyro_check",
           "FUSED_METHODS"]


@dataclass(frozen=True, eq=False)
class MethodResult:
    """One method on one log: parameters used, estimate, errors and bandwidth against the encoder."""

    method: str
    params: FilterParams
    estimate: Estimate
    errors: ErrorMetrics | None
    bandwidth: BandwidthEstimate | None

    def to_dict(self) -> dict:
        """``{"rms_deg", "max_deg", "bandwidth_hz", "bandwidth_lower_bound", "params"}`` (None without a reference)."""
        e, b = self.errors, self.bandwidth
        return {
            "rms_deg": None if e is None else _num(e.rms_deg),
            "max_deg": None if e is None else _num(e.max_deg),
            "mean_deg": None if e is None else _num(e.mean_deg),
            "bandwidth_hz": None if b is None else _num(b.bandwidth_hz),
            "bandwidth_lower_bound": None if b is None else bool(b.lower_bound),
            "params": {k: _num(v) if isinstance(v, float) else v for k, v in self.estimate.params.items()},
        }


def _num(x: float) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


@dataclass(frozen=True, eq=False)
class LogAnalysis:
    """Everything ``report`` shows for one log."""

    log: Log
    identification: Identification | None  # this log identified by itself (None: not identified here)
    identified: Identified | None
    window: Window
    results: Mapping[str, MethodResult]
    recommended: str
    reason: str
    identify_error: str | None = None
    paramset: ParamSet | None = None
    defaults: Mapping[str, FilterParams] = field(default_factory=dict)
    gyro_check: object | None = None  # tiltlog.sysid.gyro.GyroCheck: sign / unit / scale, when it could be made
    sensor_choice: SensorChoice | None = None  # with a params file: which sensor model ran, and why

    @property
    def from_params(self) -> bool:
        """True when the sensor model that ran is not this log's own identification (the file's)."""
        if self.sensor_choice is not None:
            return self.sensor_choice.used != "log"
        return self.identification is None and self.identified is not None

    @property
    def warnings(self) -> tuple[str, ...]:
        """The identification's warnings (gyro checks included), else the gyro check's alone."""
        if self.identification is not None:
            return tuple(self.identification.warnings)
        return tuple(self.gyro_check.warnings) if self.gyro_check is not None else ()

    def identify_dict(self) -> dict:
        """The identification as ``identify --json`` prints it (or the params file's ``[identified]``)."""
        if self.identification is not None and not self.from_params:
            d = self.identification.to_dict()
        elif self.identified is not None:
            d = self.identified.to_dict()
            if self.sensor_choice is None or self.sensor_choice.used == "file":
                d["from_params"] = self.paramset.source if self.paramset is not None else ""
        else:
            return {"error": self.identify_error}
        return d

    def to_dict(self, label: str | None = None) -> dict:
        """This log's entry of ``metrics.json`` (``label`` defaults to the log's source; ``sensor_choice``
        with a params file)."""
        out = {
            "log": self.log.source if label is None else label,
            "identify": self.identify_dict(),
            "window_s": [self.window.start_s, self.window.end_s],
            "has_encoder": self.log.has_encoder,
            "methods": {m: r.to_dict() for m, r in self.results.items()},
            "recommended": self.recommended,
            "recommended_reason": self.reason,
        }
        if self.sensor_choice is not None:
            out["sensor_choice"] = self.sensor_choice.to_dict()
        return out

    def to_frame(self):
        """The error table: one row per method (``method``, ``rms_deg``, ``max_deg``, ``mean_deg``,
        ``bandwidth_hz``, ``bandwidth_lower_bound``, ``recommended``); NaN where there is no encoder."""
        import pandas as pd

        rows = []
        for m, r in self.results.items():
            d = r.to_dict()
            rows.append({"method": m, **{k: (math.nan if v is None and k != "bandwidth_lower_bound" else v)
                                         for k, v in d.items() if k != "params"},
                         "recommended": m == self.recommended})
        return pd.DataFrame(rows)

    def estimates_frame(self):
        """Every method's angle over time: ``time_s``, ``encoder_deg`` (if any), ``<method>_theta_deg``."""
        import pandas as pd

        cols = {"time_s": self.log.t_s}
        if self.log.encoder_deg is not None:
            cols["encoder_deg"] = self.log.encoder_deg
        cols.update({f"{m}_theta_deg": r.estimate.theta_deg for m, r in self.results.items()})
        return pd.DataFrame(cols)


def run_one(
    method: str,
    log: Log,
    identified: Identified | None,
    paramset: ParamSet | None = None,
    overrides: Mapping[str, float] | None = None,
    window: Window | None = None,
    with_bandwidth: bool = True,
    meter: BandwidthMeter | None = None,
) -> MethodResult:
    """Resolve the parameters of ``method`` for ``log``, run it and measure it against the encoder.

    ``meter`` (one per log and window) saves recomputing the encoder's spectra for every method.
    """
    params = resolve_params(method, log, identified, paramset, overrides)
    sensor = identified.sensor if identified is not None else None
    if REGISTRY[method].needs_sensor and sensor is None:
        raise ParamsError(f"method {method!r} needs an identified sensor model: the log could not be identified")
    est = run_method(method, log, params, sensor)
    errors = bandwidth = None
    if log.encoder_deg is not None:
        errors = error_metrics(est.theta_deg, log.encoder_deg, window)
        if with_bandwidth:
            if meter is None:
                meter = BandwidthMeter(log.encoder_deg, log.sample_rate_hz, window=window)
            bandwidth = meter.measure(est.theta_deg)
    return MethodResult(method, params, est, errors, bandwidth)


def analyse(
    log: Log,
    *,
    paramset: ParamSet | None = None,
    methods: Sequence[str] = METHODS,
    skip_s: float = DEFAULT_SKIP_S,
    on_references: Callable[[LogAnalysis], None] | None = None,
) -> LogAnalysis:
    """Identify ``log``, run ``methods`` and measure them.

    ``on_references`` is called once, as soon as the log is identified and the "before" references
    ``tilt`` and ``gyro`` have run (when both are among ``methods``), with the analysis so far: its
    ``results`` hold what has run, it recommends nothing (``recommended == ""``). What a caller can
    show early -- ``report`` hands the figures that need no more to its workers then.

    With a ``paramset`` that has ``[identified]``, a log with an encoder is identified too and the
    sensor model the methods run with is chosen by :func:`tiltlog.sensor_choice.choose_sensor`
    (the file's or the log's own, by held-out prediction of this log's tilt); without an
    encoder the file's model is used.

    Without an encoder the error metrics are None and the recommendation is by design (``model``
    when a sensor model is known, else ``horizon``).

    Sequential and pure: a command that wants a second core runs whole calls in a pool around it
    (see :mod:`tiltlog.commands.report`).
    """
    from tiltlog.errors import NotIdentifiable
    from tiltlog.sysid.identify import identify

    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ParamsError(f"unknown method(s) {unknown}; choose from {list(METHODS)}")
    try:
        window = evaluation_window(log.n_samples, log.sample_rate_hz, skip_s)
    except ValueError as exc:
        raise ParamsError(str(exc)) from None

    ident = None
    ident_error = None
    choice = None
    run_params = paramset
    if paramset is not None and paramset.identified is not None:
        if log.has_encoder:  # the new log is evidence too: its own identification, weighed against the file's
            try:
                ident = identify(log)
            except NotIdentifiable as exc:
                ident_error = str(exc)
        choice = choose_sensor(log, paramset, ident, ident_error)
        identified, run_params = choice.identified, choice.paramset
    else:
        try:
            ident = identify(log)
            identified = Identified.from_identification(ident)
        except NotIdentifiable as exc:
            identified = None
            ident_error = str(exc)

    results: dict[str, MethodResult] = {}
    defaults: dict[str, FilterParams] = {}
    meter = BandwidthMeter(log.encoder_deg, log.sample_rate_hz, window=window) if log.has_encoder else None
    runnable = [m for m in methods if not (REGISTRY[m].needs_sensor and identified is None)]  # else reported unavailable
    early = on_references
    for m in runnable:
        results[m] = run_one(m, log, identified, run_params, window=window, meter=meter)
        if paramset is not None and m in paramset.methods:
            defaults[m] = resolve_params(m, log, identified, None)
        if early is not None and "tilt" in results and "gyro" in results:
            callback, early = early, None
            callback(LogAnalysis(
                log=log, identification=ident, identified=identified, window=window, results=dict(results),
                recommended="", reason="the references only: the fused methods are still running",
                identify_error=ident_error, paramset=paramset, sensor_choice=choice))

    gyro = gyro_check(log, ident)
    recommended, reason = _recommend(log, results, paramset, gyro)
    return LogAnalysis(
        log=log,
        identification=ident,
        identified=identified,
        window=window,
        results=results,
        recommended=recommended,
        reason=reason,
        identify_error=ident_error,
        paramset=paramset,
        defaults=defaults,
        gyro_check=gyro,
        sensor_choice=choice,
    )


def gyro_check(log: Log, identification=None):
    """The gyro's sign / unit / scale check: the identification's, else one against the encoder (None without).

    Cheap (a decimated regression on the encoder's rate); ``fuse`` and ``report`` make it even when
    they take the identification from a params file, so that a gyro in the wrong unit always shows.
    """
    if identification is not None:
        return identification.gyro
    if not log.has_encoder:
        return None
    from tiltlog.sysid.gyro import check_gyro
    from tiltlog.sysid.signals import prepare

    return check_gyro(prepare(log))


def _recommend(log: Log, results: Mapping[str, MethodResult], paramset: ParamSet | None,
               gyro=None) -> tuple[str, str]:
    fused = [m for m in FUSED_METHODS if m in results]
    problems = gyro.unit_problems if gyro is not None else ()
    if fused and problems:
        return "", ("the gyro unit check fails (" + "; ".join(problems)
                    + "): every fused method would be wrong until the gyro is read in its unit")
    if paramset is not None and paramset.recommended in results:
        return paramset.recommended, f"recommended by the params file {paramset.source or ''} (lowest held-out RMS when tuned)".replace("  ", " ")
    if log.encoder_deg is not None and fused:
        best = min(fused, key=lambda m: results[m].errors.rms_deg if results[m].errors else math.inf)
        e = results[best].errors
        before = results["tilt"].errors if "tilt" in results else None
        text = f"lowest RMS error against the encoder ({e.rms_deg:.3g} deg"
        if before is not None and e.rms_deg > 0:
            text += f", {before.rms_deg / e.rms_deg:.1f}x better than the raw tilt sensor"
        return best, text + ")"
    if not fused:
        return (next(iter(results)) if results else "tilt"), "only one method was run"
    pick = "model" if "model" in results else ("horizon" if "horizon" in results else fused[-1])
    return pick, "no encoder to measure against: chosen by design (uses every tilt sample and the identified sensor model)"


@dataclass(frozen=True, eq=False)
class FuseResult:
    """One method run by ``tiltlog fuse``: the result, the window and where the delay came from.

    ``t_ns`` (int64, shape of the estimate) is each estimate's time on the source's clock: the
    gyro sample's own stamp it was computed at (``Log.t_ns``), for outputs stamped as the source is.
    """

    result: MethodResult
    window: Window
    identified: Identified | None
    delay_source: str
    warnings: tuple[str, ...] = ()
    t0_ns: int | None = None
    t_ns: np.ndarray | None = None

    def to_frame(self):
        """The estimate over time: ``time_s`` (from the log's start), ``log_time_ns`` (the source's
        clock: ``t_ns``), ``theta_deg`` and, where the method has them, ``bias_dps``,
        ``gyro_corrected_dps``."""
        import pandas as pd

        est = self.result.estimate
        cols: dict = {"time_s": est.t_s}
        if self.t_ns is not None:
            cols["log_time_ns"] = self.t_ns
        cols.update(est.quantities())
        return pd.DataFrame(cols)

    def to_dict(self, label: str = "") -> dict:
        """The ``fuse --json`` summary."""
        r = self.result.to_dict()
        return {
            "log": label,
            "method": self.result.method,
            "params": r["params"],
            "delay_source": self.delay_source,
            "window_s": [self.window.start_s, self.window.end_s],
            "rms_deg": r["rms_deg"],
            "max_deg": r["max_deg"],
            "bandwidth_hz": r["bandwidth_hz"],
            "bandwidth_lower_bound": r["bandwidth_lower_bound"],
        }


def fuse_log(
    log: Log,
    *,
    method: str | None = None,
    paramset: ParamSet | None = None,
    overrides: Mapping[str, float | None] | None = None,
    skip_s: float = DEFAULT_SKIP_S,
) -> FuseResult:
    """Run one method on ``log`` as ``tiltlog fuse`` does.

    The log is identified only when needed: for ``model``, or when the delay is 'auto' (no
    ``delay_samples`` override) for a method that uses it, and the params file has no
    ``[identified]`` table.
    """
    from tiltlog.sysid.identify import identify

    if method is None:
        method = paramset.recommended if paramset is not None and paramset.recommended else "paper"
    if method not in METHODS:
        raise ParamsError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    try:
        window = evaluation_window(log.n_samples, log.sample_rate_hz, skip_s)
    except ValueError as exc:
        raise ParamsError(str(exc)) from None
    overrides = dict(overrides or {})
    explicit_delay = overrides.get("delay_samples") is not None
    in_table = paramset is not None and "delay_s" in paramset.methods.get(method, {})
    needs_ident = REGISTRY[method].needs_sensor or (method in DELAY_METHODS and not explicit_delay and not in_table)
    identified = paramset.identified if paramset is not None else None
    ident = None
    if identified is not None:
        source = f"from {paramset.source} [identified]"
    elif needs_ident:
        ident = identify(log)
        identified = Identified.from_identification(ident)
        source = "identified on this log"
    else:
        source = "given"
    if explicit_delay:
        source = "given (--delay)"
    elif in_table:
        source = f"from {paramset.source} [{method}]"
    elif method == "model":
        source += "; model uses the pure delay plus the identified lag"
    gyro = gyro_check(log, ident) if method != "tilt" else None
    warnings = tuple(ident.warnings) if ident is not None else (tuple(gyro.warnings) if gyro is not None else ())
    result = run_one(method, log, identified, paramset, overrides, window=window)
    return FuseResult(result, window, identified, source, warnings, t0_ns=log.t0_ns, t_ns=log.t_ns)
