"""One log of a survey: its figures as one flat row, or its error.

:func:`survey_one` is the task every executor of :mod:`tiltlog.population.run` runs, in this
process, in a forked worker or on a Dask worker: it takes a path and :class:`SurveyOptions` (both
picklable), reads the log, analyses it (:func:`tiltlog.analysis.analyse`: identification with its 90 %
intervals, every method against the encoder, the recommendation) and returns a
:class:`SurveyRow`. A log that cannot be read or analysed is a row with its ``error``: it never
ends a survey.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

__all__ = ["SurveyOptions", "SurveyRow", "log_digest", "survey_one", "ROW_FIELDS"]

_CHUNK = 1 << 20


def log_digest(path: str | os.PathLike) -> str:
    """SHA-256 of a log's content: the file's bytes, or for a directory (a rosbag2 bag) every file in it,
    by relative name, in sorted order. Renaming or moving a log keeps its digest; editing it does not."""
    h = hashlib.sha256()
    p = Path(path)
    files = sorted(f for f in p.rglob("*") if f.is_file()) if p.is_dir() else [p]
    for f in files:
        if p.is_dir():
            h.update(f.relative_to(p).as_posix().encode() + b"\0")
        with open(f, "rb") as fh:
            while chunk := fh.read(_CHUNK):
                h.update(chunk)
        h.update(b"\0")
    return h.hexdigest()


@dataclass(frozen=True)
class SurveyOptions:
    """What every log of one survey is read and analysed with.

    Attributes
    ----------
    map_items, unit_items : tuple of str
        ``--map`` / ``--unit`` items (``CHANNEL=SOURCE``, ``CHANNEL=UNIT``).
    rate_hz : float, optional
        ``--rate``: the grid's base rate (default: the gyro's).
    time_source, decimal : str, optional
        ``--time-source`` (MCAP), ``--decimal`` (CSV).
    params_path : str, optional
        A ``params.toml`` every log is analysed with (``--params``).
    params_digest : str
        SHA-256 of that file's bytes (part of :meth:`key`: an edited file redoes the survey).
    methods : tuple of str, optional
        The methods run (default: every method).
    skip_s : float, optional
        The warm-up left out of the errors (default 2 s).
    """

    map_items: tuple[str, ...] = ()
    unit_items: tuple[str, ...] = ()
    rate_hz: float | None = None
    time_source: str | None = None
    decimal: str | None = None
    params_path: str | None = None
    params_digest: str = ""
    methods: tuple[str, ...] | None = None
    skip_s: float | None = None

    @classmethod
    def with_params(cls, params_path: str | None, **kw) -> SurveyOptions:
        """Options with ``params_path`` and its digest filled in (None: no params file)."""
        digest = log_digest(params_path) if params_path is not None else ""
        return cls(params_path=None if params_path is None else str(params_path), params_digest=digest, **kw)

    def key(self, log_digest_hex: str) -> str:
        """The key of one log's result: its content, these options (the params file by content, not by
        name) and tiltlog's version. Equal keys give equal rows, so a resumed survey reuses them."""
        from tiltlog._version import __version__

        opts = dataclasses.asdict(self)
        opts.pop("params_path")
        blob = json.dumps({"log": log_digest_hex, "options": opts, "version": __version__}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:32]


#: The columns of a row, in order (``survey.csv``'s header). ``*_low`` / ``*_high``: the 90 % interval.
ROW_FIELDS: tuple[str, ...] = (
    "log", "error", "duration_s", "sample_rate_hz", "has_encoder",
    "delay_s", "delay_low_s", "delay_high_s",
    "group_delay_s", "group_delay_low_s", "group_delay_high_s",
    "bandwidth_hz", "bandwidth_low_hz", "bandwidth_high_hz",
    "family", "family_plausible",
    "gyro_bias_dps", "gyro_scale", "gyro_scale_low", "gyro_scale_high",
    "gyro_rail_dps", "gyro_saturation_fraction", "gyro_sign_ok",
    "tilt_noise_deg",
    "recommended", "recommended_rms_deg", "recommended_max_deg", "raw_tilt_rms_deg",
    "findings", "elapsed_s",
)


@dataclass(frozen=True)
class SurveyRow:
    """One log's figures (units in the names; None where a figure could not be measured).

    ``error`` is the one-line reason a log could not be read or analysed (then only ``log`` and
    ``elapsed_s`` are set); ``findings`` the log's warnings and checks, ``" | "``-separated.
    """

    log: str
    error: str | None = None
    duration_s: float | None = None
    sample_rate_hz: float | None = None
    has_encoder: bool | None = None
    delay_s: float | None = None
    delay_low_s: float | None = None
    delay_high_s: float | None = None
    group_delay_s: float | None = None
    group_delay_low_s: float | None = None
    group_delay_high_s: float | None = None
    bandwidth_hz: float | None = None
    bandwidth_low_hz: float | None = None
    bandwidth_high_hz: float | None = None
    family: str | None = None
    family_plausible: str | None = None
    gyro_bias_dps: float | None = None
    gyro_scale: float | None = None
    gyro_scale_low: float | None = None
    gyro_scale_high: float | None = None
    gyro_rail_dps: float | None = None
    gyro_saturation_fraction: float | None = None
    gyro_sign_ok: bool | None = None
    tilt_noise_deg: float | None = None
    recommended: str | None = None
    recommended_rms_deg: float | None = None
    recommended_max_deg: float | None = None
    raw_tilt_rms_deg: float | None = None
    findings: str = ""
    elapsed_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """The row as plain JSON values, in :data:`ROW_FIELDS` order."""
        return {f: getattr(self, f) for f in ROW_FIELDS}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SurveyRow:
        """A row read back from ``survey.jsonl`` (unknown keys ignored, so an older row still reads)."""
        return cls(**{f: d[f] for f in ROW_FIELDS if f in d})


def _finite(x) -> float | None:
    if x is None:
        return None
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _interval(intervals: Mapping[str, Any], name: str) -> tuple[float | None, float | None]:
    iv = intervals.get(name)
    if not iv or len(iv) != 2:
        return None, None
    return _finite(iv[0]), _finite(iv[1])


def row_of(analysis, label: str, elapsed_s: float = 0.0) -> SurveyRow:
    """The :class:`SurveyRow` of one :class:`~tiltlog.analysis.LogAnalysis`."""
    log = analysis.log
    fields: dict[str, Any] = {"duration_s": _finite(log.duration_s), "sample_rate_hz": _finite(log.sample_rate_hz),
                              "has_encoder": bool(log.has_encoder)}
    findings = list(log.warnings)
    ident = analysis.identification
    if ident is not None:
        d = ident.to_dict()
        iv = d.get("intervals") or {}
        fields.update(delay_s=_finite(d.get("delay_s")), group_delay_s=_finite(d.get("group_delay_s")),
                      bandwidth_hz=_finite(d.get("bandwidth_hz")), family=(d.get("model") or {}).get("kind"),
                      family_plausible=",".join(d.get("family_plausible") or ()) or None,
                      gyro_bias_dps=_finite(d.get("gyro_bias_dps")), gyro_scale=_finite(d.get("gyro_scale")),
                      gyro_scale_low=_finite(d.get("gyro_scale_low")), gyro_scale_high=_finite(d.get("gyro_scale_high")),
                      gyro_rail_dps=_finite(d.get("gyro_saturation_dps")),
                      gyro_saturation_fraction=_finite(d.get("gyro_saturation_fraction")),
                      gyro_sign_ok=d.get("gyro_sign_ok"))
        fields["delay_low_s"], fields["delay_high_s"] = _interval(iv, "delay_s")
        fields["group_delay_low_s"], fields["group_delay_high_s"] = _interval(iv, "group_delay_s")
        fields["bandwidth_low_hz"], fields["bandwidth_high_hz"] = _interval(iv, "bandwidth_hz")
        findings.extend(d.get("warnings") or ())
        fields["tilt_noise_deg"] = _tilt_noise_deg(log, ident.model)
    elif analysis.identify_error:
        findings.append(f"not identified: {analysis.identify_error}")
    rec = analysis.recommended or None
    fields["recommended"] = rec
    if rec is not None and rec in analysis.results and analysis.results[rec].errors is not None:
        e = analysis.results[rec].errors
        fields.update(recommended_rms_deg=_finite(e.rms_deg), recommended_max_deg=_finite(e.max_deg))
    elif not rec:
        findings.append(f"nothing recommended: {analysis.reason}")
    raw = analysis.results.get("tilt")
    if raw is not None and raw.errors is not None:
        fields["raw_tilt_rms_deg"] = _finite(raw.errors.rms_deg)
    fields["findings"] = " | ".join(dict.fromkeys(str(f) for f in findings))
    return SurveyRow(log=label, elapsed_s=round(elapsed_s, 3), **fields)


def _tilt_noise_deg(log, sensor) -> float | None:
    from tiltlog.sysid.noise import tilt_noise_var

    var, _how = tilt_noise_var(log, sensor)
    return _finite(math.sqrt(var)) if var == var and var >= 0 else None


def survey_one(path: str, options: SurveyOptions, label: str | None = None) -> SurveyRow:
    """Read and analyse one log as ``options`` say; its row, or a row with its error (never raises for a bad
    log: a survey of a thousand logs is not ended by one).

    An error that is not a :class:`~tiltlog.errors.TiltlogError` (a bug) is a row too,
    its message starting ``internal error`` so that it is told apart.
    """
    from tiltlog.errors import TiltlogError
    from tiltlog.messages import clean_message

    label = str(path) if label is None else label
    t0 = time.perf_counter()
    try:
        analysis = _analyse(path, options)
        return row_of(analysis, label, time.perf_counter() - t0)
    except (TiltlogError, OSError, MemoryError) as exc:
        text = clean_message(str(exc) if not isinstance(exc, OSError) else (exc.strerror or str(exc)))
        text = text.removeprefix(f"{path}: ")  # the row names its log already
        return SurveyRow(log=label, error=text or type(exc).__name__, elapsed_s=round(time.perf_counter() - t0, 3))
    except Exception as exc:  # a bug: still a row, and the survey goes on
        return SurveyRow(log=label, error=f"internal error: {type(exc).__name__}: {clean_message(str(exc))}",
                         elapsed_s=round(time.perf_counter() - t0, 3))


def _analyse(path: str, options: SurveyOptions):
    """Read ``path`` and analyse it as every command does (the channel check of :func:`require_usable`, the
    params file, :func:`tiltlog.analysis.analyse`)."""
    import warnings

    from tiltlog.analysis import analyse
    from tiltlog.filters import METHODS
    from tiltlog.io import load_log
    from tiltlog.io.sanity import require_usable
    from tiltlog.io.spec import parse_spec
    from tiltlog.metrics import DEFAULT_SKIP_S

    paramset = None
    if options.params_path is not None:
        from tiltlog.io.params_file import read_params
        from tiltlog.paramset import ParamSet

        paramset = ParamSet.from_tables(read_params(options.params_path), source=options.params_path)
    spec = parse_spec(list(options.map_items), list(options.unit_items), options.decimal)
    with warnings.catch_warnings():  # the log's own warnings are its findings; numpy's are not a user's
        warnings.simplefilter("ignore", RuntimeWarning)
        log = require_usable(load_log(path, spec, rate_hz=options.rate_hz, time_source=options.time_source),
                             ("tilt", "gyro"), optional=("encoder",))
        return analyse(log, paramset=paramset, methods=METHODS if options.methods is None else options.methods,
                       skip_s=DEFAULT_SKIP_S if options.skip_s is None else options.skip_s)
