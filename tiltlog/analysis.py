"""One log, every method: identify (or take a params file), run the filters, measure them.

This is what ``report`` and ``check`` run per log and what ``fuse --json`` summarises; it only
takes in-memory objects (a :class:`~tiltlog.log.Log`, a :class:`~tiltlog.paramset.ParamSet`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, Mapping, Sequence

from tiltlog.errors import ParamsError
from tiltlog.findings import Finding, blocking, findings_dicts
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
from tiltlog.paramset import Identified, ParamSet
from tiltlog.resolve import ResolvedFilter, log_evidence, resolve_filter
from tiltlog.sensor_choice import SensorChoice
from tiltlog.sysid.identification import Identification

if TYPE_CHECKING:
    import numpy as np

__all__ = ["MethodResult", "LogAnalysis", "FuseResult", "analyse", "run_one", "run_resolved", "fuse_log", "gyro_check",
           "channel_check", "FUSED_METHODS"]


@dataclass(frozen=True, eq=False)
class MethodResult:
    """One method on one log: parameters used, estimate, errors and bandwidth against the encoder."""

    method: str
    params: FilterParams
    estimate: Estimate
    errors: ErrorMetrics | None
    bandwidth: BandwidthEstimate | None
    resolved: ResolvedFilter | None = None  # what ran and where each value came from (tiltlog.resolve)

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
            **({"filter": self.resolved.to_dict()} if self.resolved is not None else {}),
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
        """The identification's warnings (gyro checks included), else the channel and gyro checks' sentences."""
        if self.identification is not None:
            return tuple(self.identification.warnings)
        return tuple(f.text for f in self.findings)

    channel_findings: tuple[Finding, ...] = ()  # without this log's identification: the channel checks'

    @property
    def findings(self) -> tuple[Finding, ...]:
        """What the checks found (typed): the identification's, else the channel and gyro checks'."""
        if self.identification is not None:
            return tuple(self.identification.findings)
        from tiltlog.sysid.channels import combine

        return combine(self.channel_findings, self.gyro_check.findings if self.gyro_check is not None else ())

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
            "findings": findings_dicts(self.findings),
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
    """Run ``method`` on ``log`` with ``identified`` and ``paramset``'s table as they are (no choice by the
    log's encoder: :func:`tiltlog.resolve.resolve_filter` with ``choose=False``), and measure it.

    For studies and tests that fix the identification; the commands resolve through
    :func:`tiltlog.resolve.resolve_filter` and run with :func:`run_resolved`.
    """
    from dataclasses import replace

    ps = replace(paramset, identified=identified) if paramset is not None else (
        ParamSet(identified=identified) if identified is not None else None)
    resolved = resolve_filter(method, log_evidence(log, ps, identify=False), ps, overrides, choose=False)
    return run_resolved(resolved, log, window, with_bandwidth=with_bandwidth, meter=meter)


def run_resolved(resolved: ResolvedFilter, log: Log, window: Window | None = None, *, with_bandwidth: bool = True,
                 meter: BandwidthMeter | None = None) -> MethodResult:
    """Run a resolved filter on ``log`` and measure it against the encoder.

    ``meter`` (one per log and window) saves recomputing the encoder's spectra for every method.
    """
    est = resolved.estimate
    if est is None:
        est = run_method(resolved.method, log, resolved.params, resolved.sensor)
    errors = bandwidth = None
    if log.encoder_deg is not None:
        errors = error_metrics(est.theta_deg, log.encoder_deg, window)
        if with_bandwidth:
            if meter is None:
                ident = resolved.identified   # the band its identification's motion excites
                band = ident.figures.get("excited_band_hz") if ident is not None else None
                meter = BandwidthMeter(log.encoder_deg, log.sample_rate_hz, window=window, band_hz=band)
            bandwidth = meter.measure(est.theta_deg)
    return MethodResult(resolved.method, resolved.params, est, errors, bandwidth, resolved)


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

    Every method is resolved by :func:`tiltlog.resolve.resolve_filter` -- the one resolution
    ``fuse`` uses too, so a row here equals ``fuse`` for that method, log and file. With a
    ``paramset`` and an encoder, the log's encoder decides between the file's tuned values (on the
    file's or this log's sensor model) and the untuned CLI defaults, and the recommendation is the
    lowest RMS; without an encoder the file runs as it is and recommends.

    Without an encoder the error metrics are None and the recommendation is by design (``model``
    when a sensor model is known, else ``horizon``).

    Sequential and pure: a command that wants a second core runs whole calls in a pool around it
    (see :mod:`tiltlog.commands.report`).
    """
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ParamsError(f"unknown method(s) {unknown}; choose from {list(METHODS)}")
    try:
        window = evaluation_window(log.n_samples, log.sample_rate_hz, skip_s)
    except ValueError as exc:
        raise ParamsError(str(exc)) from None
    ev = log_evidence(log, paramset, identify=True, skip_s=skip_s)
    ident, ident_error, choice = ev.identification, ev.identify_error, ev.sensor_choice
    file_id = paramset.identified if paramset is not None else None
    identified = ev.own if ev.own is not None else file_id
    if choice is not None:
        identified = choice.identified
    elif file_id is not None and (not log.has_encoder or ev.own is None):
        identified = file_id

    results: dict[str, MethodResult] = {}
    defaults: dict[str, FilterParams] = {}
    # bandwidths only inside the band this log's motion excites (its own identification's, else the file's)
    band = ident.excited_band_hz if ident is not None else (
        identified.figures.get("excited_band_hz") if identified is not None else None)
    meter = BandwidthMeter(log.encoder_deg, log.sample_rate_hz, window=window, band_hz=band) \
        if log.has_encoder else None
    has_sensor = ev.own is not None or file_id is not None
    runnable = [m for m in methods if not (REGISTRY[m].needs_sensor and not has_sensor)]  # else reported unavailable
    early = on_references
    for m in runnable:
        resolved = resolve_filter(m, ev, paramset)
        results[m] = run_resolved(resolved, log, window, meter=meter)
        if paramset is not None and m in paramset.methods and not (REGISTRY[m].needs_sensor and ev.own is None):
            defaults[m] = resolve_filter(m, ev, None).params
        if early is not None and "tilt" in results and "gyro" in results:
            callback, early = early, None
            callback(LogAnalysis(
                log=log, identification=ident, identified=identified, window=window, results=dict(results),
                recommended="", reason="the references only: the fused methods are still running",
                identify_error=ident_error, paramset=paramset, sensor_choice=choice))

    gyro = gyro_check(log, ident)
    channel = channel_check(log, ident)
    from tiltlog.sysid.channels import combine

    findings = ident.findings if ident is not None else combine(channel, gyro.findings if gyro is not None else ())
    recommended, reason = _recommend(log, results, paramset, findings)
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
        channel_findings=channel,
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
    from tiltlog.sysid.gyro import check_gyro, gyro_unit
    from tiltlog.sysid.gyro_scale import estimate_gyro_scale
    from tiltlog.sysid.signals import prepare

    return check_gyro(prepare(log), scale=estimate_gyro_scale(log), unit=gyro_unit(log))


def channel_check(log: Log, identification=None) -> tuple[Finding, ...]:
    """The channel checks (swaps, the tilt's unit and sign: :func:`tiltlog.sysid.channels.check_channels`):
    the identification's when there is one (they are among its findings), else made on the log."""
    if identification is not None or not log.has_encoder:
        return ()
    from tiltlog.sysid.channels import check_channels

    return check_channels(log)


def _recommend(log: Log, results: Mapping[str, MethodResult], paramset: ParamSet | None,
               findings: Sequence[Finding] = ()) -> tuple[str, str]:
    fused = [m for m in FUSED_METHODS if m in results]
    problems = blocking(findings)
    if fused and problems:
        what = "gyro unit" if all(f.channel == "gyro" and f.code.startswith("gyro.") for f in problems) else "channel"
        return "", (f"the {what} check fails (" + "; ".join(f.text for f in problems)
                    + "): every fused method would be wrong until that is fixed")
    file_rec = paramset.recommended if paramset is not None and paramset.recommended in results else None
    if log.encoder_deg is not None and fused:
        best = min(fused, key=lambda m: (results[m].errors.rms_deg if results[m].errors else math.inf,
                                         m != file_rec))
        e = results[best].errors
        before = results["tilt"].errors if "tilt" in results else None
        text = f"lowest RMS error against the encoder ({e.rms_deg:.3g} deg"
        if before is not None and e.rms_deg > 0:
            text += f", {before.rms_deg / e.rms_deg:.1f}x better than the raw tilt sensor"
        text += ")"
        if file_rec is not None:
            src = paramset.source or "the params file"
            text += (f"; {src} recommends it too" if file_rec == best else
                     f"; {src} recommends {file_rec} ({results[file_rec].errors.rms_deg:.3g} deg on this log)")
        return best, text
    if file_rec is not None:
        return file_rec, f"recommended by the params file {paramset.source or ''} (lowest held-out RMS when tuned)".replace("  ", " ")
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
    findings: tuple[Finding, ...] = ()

    @property
    def blocking(self) -> tuple[Finding, ...]:
        """The findings that make this result untrustworthy (a gyro in the wrong unit or sign)."""
        return blocking(self.findings)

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
            **({"filter": r["filter"]} if "filter" in r else {}),
            "findings": findings_dicts(self.findings),
        }


def fuse_log(
    log: Log,
    *,
    method: str | None = None,
    paramset: ParamSet | None = None,
    overrides: Mapping[str, float | None] | None = None,
    skip_s: float = DEFAULT_SKIP_S,
) -> FuseResult:
    """Run one method on ``log`` as ``tiltlog fuse`` does: resolved by :func:`tiltlog.resolve.resolve_filter`.

    The log is identified when needed: for ``model``, or when the delay is 'auto' (no
    ``delay_samples`` override) for a method that uses it and the params file has no
    ``[identified]`` table -- and, with a params file on a log with an encoder, to weigh the file
    against the log's own evidence exactly as ``report`` does (so its RMS equals ``report``'s row).
    """
    if method is None:
        method = paramset.recommended if paramset is not None and paramset.recommended else "paper"
    if method not in METHODS:
        raise ParamsError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    try:
        window = evaluation_window(log.n_samples, log.sample_rate_hz, skip_s)
    except ValueError as exc:
        raise ParamsError(str(exc)) from None
    overrides = dict(overrides or {})
    table = paramset.methods.get(method, {}) if paramset is not None else {}
    needs_ident = (paramset is None or paramset.identified is None) and (
        REGISTRY[method].needs_sensor
        or (method in DELAY_METHODS and overrides.get("delay_samples") is None and "delay_s" not in table))
    ev = log_evidence(log, paramset, identify=True if needs_ident else None, skip_s=skip_s)
    if needs_ident and ev.identification is None:
        from tiltlog.errors import NotIdentifiable

        raise NotIdentifiable(ev.identify_error or "the log could not be identified")
    resolved = resolve_filter(method, ev, paramset, overrides)
    delay = resolved.origins.get("delay_samples")
    if delay is None:
        source = "not used"
    elif delay.source == "flag":
        source = "given (--delay)"
    elif delay.source == "tuned":
        source = f"from {delay.detail}"
    elif delay.source == "identified":
        source = delay.detail.split(" of ", 1)[-1].split(" at ")[0]
        source = f"from {source}" if source.startswith("[identified]") else "identified on this log"
    else:
        source = "default (no delay known)"
    if method == "model":
        source = "model uses the pure delay plus the identified lag"
    ident = ev.identification
    gyro = gyro_check(log, ident) if method != "tilt" else None
    if ident is not None:
        warnings, findings = tuple(ident.warnings), tuple(ident.findings)
    else:
        from tiltlog.sysid.channels import combine

        findings = combine(channel_check(log), gyro.findings if gyro is not None else ())
        warnings = tuple(f.text for f in findings)
    from tiltlog.resolve import rate_mismatch

    mismatch = rate_mismatch(paramset, log.sample_rate_hz)
    if mismatch:
        warnings += (mismatch,)
    result = run_resolved(resolved, log, window)
    return FuseResult(result, window, resolved.identified, source, warnings, t0_ns=log.t0_ns, t_ns=log.t_ns,
                      findings=findings)
