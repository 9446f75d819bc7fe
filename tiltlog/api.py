"""The Python API: what the CLI commands call, for notebooks and scripts.

Each function takes in-memory objects (or a path, for :func:`load`) and returns a typed result
with ``to_frame()`` (a :class:`pandas.DataFrame`, units in the column names) and ``to_dict()``
(JSON-able, the object the matching ``--json`` option prints)::

    import tiltlog
    log = tiltlog.load("sample_logs/swing.csv")
    ident = tiltlog.identify(log)          # IdentifyResult
    est = tiltlog.fuse(log, "model")       # FuseResult: est.to_frame() has time_s, theta_deg, ...
    table = tiltlog.analyse(log).to_frame()  # the error table, one row per method

This module is thin on purpose: it names and checks arguments and delegates to
:mod:`tiltlog.io`, :mod:`tiltlog.sysid.identify`, :mod:`tiltlog.analysis` and :mod:`tiltlog.tune`.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from typing import Mapping, Sequence

from tiltlog.errors import ParamsError
from tiltlog.log import Log

__all__ = ["load", "identify", "fuse", "resolve", "analyse", "tune", "survey", "IdentifyResult", "TuneReport",
           "as_paramset"]


def _items(arg, what: str) -> list[str]:
    """``{"gyro": "x"}`` or ``["gyro=x"]`` (or None) as ``CHANNEL=VALUE`` strings."""
    if arg is None:
        return []
    if isinstance(arg, Mapping):
        return [f"{k}={v}" for k, v in arg.items()]
    if isinstance(arg, str):
        return [arg]
    try:
        return [str(x) for x in arg]
    except TypeError:
        raise ParamsError(f"{what} must be a mapping CHANNEL -> value or a list of 'CHANNEL=VALUE' strings, "
                          f"not {type(arg).__name__}") from None


def load(path: str | os.PathLike, map: Mapping[str, str] | Sequence[str] | None = None,  # noqa: A002 (CLI name)
         unit: Mapping[str, str] | Sequence[str] | None = None, rate: float | None = None,
         time_source: str | None = None, decimal: str | None = None, skip_rows: int | None = None) -> Log:
    """Read a CSV or MCAP log (or a rosbag2 directory) onto one grid, as every command does.

    Parameters
    ----------
    path : str or os.PathLike
        The log (format by content).
    map : mapping or sequence of str, optional
        Where channels come from: ``{"gyro": "/imu/data.angular_velocity.y"}`` or
        ``["gyro=/imu/data.angular_velocity.y"]`` (CHANNEL: time, tilt, gyro, encoder).
    unit : mapping or sequence of str, optional
        Units in the file: ``{"gyro": "-rad/s", "time": "ms"}``.
    rate : float, optional
        Base rate of the grid in Hz (default: the gyro's).
    time_source : {None, "header", "log", "publish"}
        MCAP timestamps.
    decimal : {None, ".", ","}
        CSV decimal mark (None: detected).
    skip_rows : int, optional
        CSV lines at the top that are not the table (None: boot text before the header is found and skipped).

    Returns
    -------
    Log
        Its ``warnings`` say what was dropped or assumed.
    """
    from tiltlog.io import load_log
    from tiltlog.io.spec import parse_spec

    spec = parse_spec(_items(map, "map"), _items(unit, "unit"), decimal, skip_rows)
    return load_log(path, spec, rate_hz=rate, time_source=time_source)


def _usable(log: Log, need=("tilt", "gyro"), optional=("encoder",)) -> Log:
    """``log`` as the commands compute from it: a needed channel without signal raises, an optional one is left out
    (:func:`tiltlog.io.sanity.require_usable`, the same check every command makes)."""
    from tiltlog.io.sanity import require_usable

    return require_usable(log, need, optional=optional)


def as_paramset(params):
    """``None``, a :class:`~tiltlog.paramset.ParamSet` or the path of a ``params.toml`` -> ParamSet or None."""
    from tiltlog.paramset import ParamSet

    if params is None or isinstance(params, ParamSet):
        return params
    if isinstance(params, (str, os.PathLike)):
        from tiltlog.io.params_file import read_params

        return ParamSet.from_tables(read_params(params), source=str(params))
    raise ParamsError(f"params must be None, a ParamSet or the path of a params.toml, not {type(params).__name__}")


# ------------------------------------------------------------------------------------------- identify
@dataclass(frozen=True, eq=False)
class IdentifyResult:
    """The identification of one or several logs (one :class:`Identification` each, or one for all).

    ``identification`` is the first (the only one for a single log); ``to_frame()`` has one row
    per log (``log`` and the scalar figures of ``identify --json``: ``delay_s``, ``group_delay_s``,
    ``bandwidth_hz``, ``gyro_bias_dps``, ...); ``bode_frame()`` the measured and fitted response.
    """

    identifications: tuple
    labels: tuple[str, ...]

    @property
    def identification(self):
        return self.identifications[0]

    def to_dict(self) -> dict:
        """``identify --json``'s object for one log; ``{"logs": [...]}`` (each with ``log``) for several."""
        if len(self.identifications) == 1:
            return self.identification.to_dict()
        return {"logs": [{"log": lab, **i.to_dict()} for lab, i in zip(self.labels, self.identifications)]}

    def to_frame(self):
        import pandas as pd

        rows = []
        for lab, ident in zip(self.labels, self.identifications):
            d = ident.to_dict()
            row = {"log": lab, **{k: v for k, v in d.items() if v is None or isinstance(v, (int, float, str, bool))}}
            row["model_kind"] = d["model"].get("kind")
            rows.append(row)
        return pd.DataFrame(rows)

    def bode_frame(self, index: int = 0):
        """``f_hz, magnitude_db, phase_deg, coherence, model_magnitude_db, model_phase_deg`` of one log's fit."""
        import numpy as np
        import pandas as pd

        ident = self.identifications[index]
        if ident.fit is None:
            raise ParamsError("no frequency response: the identification has no Bode fit")
        r = ident.fit.response
        Hm = ident.fit.predicted(r.f_hz, ident.model)
        return pd.DataFrame({
            "f_hz": r.f_hz, "magnitude_db": 20 * np.log10(np.abs(r.H)),
            "phase_deg": np.degrees(np.angle(r.H)), "coherence": r.coherence,
            "model_magnitude_db": 20 * np.log10(np.abs(Hm)), "model_phase_deg": np.degrees(np.angle(Hm)),
        })


def identify(log_or_logs: Log | Sequence[Log], *, separately: bool = False) -> IdentifyResult:
    """Identify the tilt sensor (delay, Bode fit, bandwidth, 90 % intervals) and check the gyro.

    Several logs of one rig get **one** sensor model fitted to all of them (``tiltlog identify A B``;
    each needs an encoder); ``separately=True`` identifies each log on its own (one row each).

    Raises
    ------
    NotIdentifiable
        When a log cannot be identified (the message says why).
    """
    from tiltlog.sysid.identify import identify as run_identify

    logs = [log_or_logs] if isinstance(log_or_logs, Log) else list(log_or_logs)
    if not logs or not all(isinstance(x, Log) for x in logs):
        raise ParamsError("identify takes a Log or a non-empty sequence of Logs (tiltlog.load(path))")
    logs = [_usable(x) for x in logs]
    if separately or len(logs) == 1:
        return IdentifyResult(tuple(run_identify(x) for x in logs), tuple(x.source for x in logs))
    return IdentifyResult((run_identify(logs),), (" + ".join(x.source for x in logs),))


# ----------------------------------------------------------------------------------------------- fuse
def fuse(log: Log, method: str | None = None, params=None, *, skip_s: float | None = None, **overrides):
    """Replay one fusion method on ``log`` causally (``tiltlog fuse``).

    Parameters
    ----------
    log : Log
    method : str, optional
        One of :data:`tiltlog.filters.METHODS`; default the params file's ``recommended``, else ``paper``.
    params : ParamSet, str or os.PathLike, optional
        A parameter set or the path of a ``params.toml``.
    skip_s : float, optional
        Warm-up left out of the errors (default 2 s).
    **overrides
        :class:`~tiltlog.filters.FilterParams` fields the method uses (``beta_rad_s=2``,
        ``delay_samples=40``, ...). A name that is not a parameter, or one the method does not
        use, is an error (never silently ignored); ``None`` means "not given".

    Returns
    -------
    FuseResult
        ``to_frame()``: ``time_s``, ``theta_deg`` and, where the method has them, ``bias_dps`` and
        ``gyro_corrected_dps`` (plus ``log_time_ns``, the source's clock, when known).
    """
    from tiltlog.analysis import fuse_log
    from tiltlog.filters import METHODS, FilterParams, params_used
    from tiltlog.metrics import DEFAULT_SKIP_S

    paramset = as_paramset(params)
    if method is None:
        method = paramset.recommended if paramset is not None and paramset.recommended else "paper"
    if method not in METHODS:
        raise ParamsError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    given = {k: v for k, v in overrides.items() if v is not None}
    fields = {f.name for f in dataclasses.fields(FilterParams)}
    unknown = sorted(set(given) - fields)
    if unknown:
        raise ParamsError(f"unknown parameter(s) {', '.join(unknown)}; parameters are {', '.join(sorted(fields))}")
    unused = sorted(set(given) - set(params_used(method)))
    if unused:
        raise ParamsError(f"method {method} does not use {', '.join(unused)} (it uses "
                          f"{', '.join(params_used(method)) or 'no parameters'})")
    return fuse_log(_usable(log), method=method, paramset=paramset, overrides=given,
                    skip_s=DEFAULT_SKIP_S if skip_s is None else skip_s)


def resolve(log: Log | None, method: str | None = None, params=None, **flags):
    """The filter ``method`` runs on ``log`` with ``params`` and ``flags``, and where each value came from.

    The one resolution (:func:`tiltlog.resolve.resolve_filter`) that :func:`fuse`, :func:`analyse`, ``tune``
    and ``export`` use; ``log=None`` resolves at the params file's rate (as ``export`` without ``--log``).

    Returns
    -------
    ResolvedFilter
        ``params``, ``identified``, ``sample_rate_hz``, ``origins`` (per value: ``source``, ``detail``),
        ``ran`` and ``reason``; ``to_dict()`` the ``filter`` entry of ``fuse --json`` / ``metrics.json``.
    """
    from tiltlog.resolve import resolve_filter

    paramset = as_paramset(params)
    if method is None:
        method = paramset.recommended if paramset is not None and paramset.recommended else "paper"
    return resolve_filter(method, _usable(log) if log is not None else None, paramset, flags)


# -------------------------------------------------------------------------------------------- analyse
def analyse(log: Log, params=None, *, methods: Sequence[str] | None = None, skip_s: float | None = None):
    """Identify ``log`` (unless ``params`` has ``[identified]``), run every method and measure it.

    Returns a :class:`~tiltlog.analysis.LogAnalysis`: ``to_frame()`` is the error table (one row per
    method: ``rms_deg``, ``max_deg``, ``mean_deg``, ``bandwidth_hz``, ...), ``to_dict()`` the
    ``metrics.json`` entry of the log.
    """
    from tiltlog.analysis import analyse as run_analyse
    from tiltlog.filters import METHODS
    from tiltlog.metrics import DEFAULT_SKIP_S

    return run_analyse(_usable(log), paramset=as_paramset(params), methods=METHODS if methods is None else tuple(methods),
                       skip_s=DEFAULT_SKIP_S if skip_s is None else skip_s)


# ----------------------------------------------------------------------------------------------- tune
@dataclass(frozen=True, eq=False)
class TuneReport:
    """What :func:`tune` found (``result``, a :class:`~tiltlog.tune.TuneResult`) and on which logs."""

    result: object
    log_label: str
    validate_labels: tuple[str, ...] = ()

    @property
    def recommended(self) -> str:
        return self.result.recommended

    def paramset(self):
        """The :class:`~tiltlog.paramset.ParamSet` that ``tune -o params.toml`` writes."""
        return self.result.paramset()

    def to_dict(self) -> dict:
        """``tune --json``'s object."""
        from tiltlog.render.tune_text import tuning_dict

        return tuning_dict(self.result, self.log_label, list(self.validate_labels))

    def to_frame(self):
        """One row per tuned method: RMS at the start, tuned, held out, and the tuned parameters."""
        import pandas as pd

        rows = []
        for m, t in self.result.methods.items():
            row = {"method": m, "rms_start_deg": t.rms_start_deg, "rms_tuned_deg": t.rms_tuned_deg,
                   "held_out_rms_deg": t.score_deg, "kept_start": t.kept_start, "evaluations": t.evaluations,
                   "recommended": m == self.result.recommended}
            row.update(dict(t.chosen))
            rows.append(row)
        return pd.DataFrame(rows)

    def format(self) -> str:
        from tiltlog.render.tune_text import format_tuning

        return format_tuning(self.result, self.log_label, list(self.validate_labels))


def tune(logs: Log | Sequence[Log], params=None, *, methods: Sequence[str] | None = None,
         validate: Sequence[Log] = (), skip_s: float | None = None, progress=None) -> TuneReport:
    """Tune each method's parameters against the encoders of ``logs`` (one or several of one rig).

    Several logs are tuned together (their mean error, judged leave-one-log-out); ``validate``
    logs are held out. ``params`` may supply ``[identified]`` (else the logs are identified together).
    """
    from tiltlog.errors import TiltlogError
    from tiltlog.metrics import DEFAULT_SKIP_S
    from tiltlog.tune import SEARCH_SPACE, identify_for_tuning, tune as run_tune

    logs = [logs] if isinstance(logs, Log) else list(logs)
    if not logs or not all(isinstance(x, Log) for x in logs):
        raise ParamsError("tune takes a Log or a non-empty sequence of Logs")
    logs = [_usable(x, ("tilt", "gyro", "encoder"), ()) if x.encoder_deg is not None else x for x in logs]
    validate = [_usable(x, ("tilt", "gyro", "encoder"), ()) if x.encoder_deg is not None else x for x in validate]
    for lg in logs:
        if lg.encoder_deg is None:
            raise TiltlogError(f"{lg.source or 'the log'}: tuning needs an encoder in the log to measure errors against")
    paramset = as_paramset(params)
    if paramset is not None and paramset.identified is not None:
        identified = paramset.identified
    else:
        if progress:
            progress(f"identifying {', '.join(lg.source for lg in logs)}")
        identified = identify_for_tuning(logs)
    names = tuple(SEARCH_SPACE) if methods is None else tuple(methods)
    result = run_tune(logs, identified, methods=names, validate=list(validate),
                      skip_s=DEFAULT_SKIP_S if skip_s is None else skip_s, progress=progress)
    return TuneReport(result, ", ".join(lg.source for lg in logs), tuple(x.source for x in validate))



# --------------------------------------------------------------------------------------------- survey
def survey(paths: str | os.PathLike | Sequence[str | os.PathLike], params: str | os.PathLike | None = None, *,
           jobs: int | None = None, scheduler: str | None = None, store: str | os.PathLike | None = None,
           map: Mapping[str, str] | Sequence[str] | None = None,  # noqa: A002 (CLI name)
           unit: Mapping[str, str] | Sequence[str] | None = None, rate: float | None = None,
           time_source: str | None = None, decimal: str | None = None, methods: Sequence[str] | None = None,
           skip_s: float | None = None, on_row=None):
    """Survey many logs of one kind of rig (``tiltlog survey``): one row per log, who is out of family.

    Parameters
    ----------
    paths : path, glob pattern, or a sequence of them
        The logs (``"bench/*.csv"`` patterns are expanded; a pattern that matches nothing is an error).
    params : str or os.PathLike, optional
        A ``params.toml`` every log is analysed with.
    jobs : int, optional
        Logs analysed at once on local worker processes (default: every usable CPU; 1: in this process).
    scheduler : str, optional
        The address of a ``dask.distributed`` scheduler to run on instead (``pip install 'tiltlog[dask]'``).
    store : str or os.PathLike, optional
        A directory whose ``survey.jsonl`` keeps each finished row (and that a later call with the same
        logs and options reuses: a survey stopped halfway redoes only what it had not finished).
    map, unit, rate, time_source, decimal
        The channel options, as :func:`load` takes them, for every log.
    methods : sequence of str, optional
        The methods run on each log (default: all).
    skip_s : float, optional
        Warm-up left out of the errors (default 2 s).
    on_row : callable, optional
        ``on_row(task, row, progress)`` after each log.

    Returns
    -------
    SurveyResult
        ``rows`` (one :class:`~tiltlog.population.row.SurveyRow` per log, in the order given; a log that
        could not be analysed has its ``error``), ``outliers``, ``summaries``; ``to_frame()``, ``to_dict()``.
    """
    from tiltlog.io.spec import parse_spec
    from tiltlog.parallel import usable_cpus
    from tiltlog.population.row import SurveyOptions
    from tiltlog.population.run import Store, expand_paths, run_survey

    items = [os.fspath(paths)] if isinstance(paths, (str, os.PathLike)) else [os.fspath(p) for p in paths]
    maps, units = _items(map, "map"), _items(unit, "unit")
    parse_spec(maps, units, decimal)  # a malformed item fails here, before any log is read
    if params is not None:
        as_paramset(params)  # an unreadable params file fails once, here
    if jobs is not None and (not isinstance(jobs, int) or jobs < 1):
        raise ParamsError(f"jobs must be a whole number >= 1, not {jobs!r}")
    options = SurveyOptions.with_params(None if params is None else os.fspath(params), map_items=tuple(maps),
                                        unit_items=tuple(units), rate_hz=rate, time_source=time_source,
                                        decimal=decimal, methods=None if methods is None else tuple(methods),
                                        skip_s=skip_s)
    st = None
    if store is not None:
        os.makedirs(store, exist_ok=True)
        st = Store(store)
    return run_survey(expand_paths(items), options, jobs=usable_cpus() if jobs is None else jobs,
                      scheduler=scheduler, store=st, on_row=on_row)
