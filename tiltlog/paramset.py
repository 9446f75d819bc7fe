"""The parameter file (``params.toml``) as typed objects, and how parameters are resolved for a log.

One file format for the whole tool. ``identify -o`` writes the ``[identified]`` table, ``tune -o``
adds one table per method and ``recommended``; ``fuse --params``, ``report --params`` and ``check``
read it::

    recommended = "model"            # tune: lowest held-out RMS

    [identified]                     # identify --json, flattened
    sample_rate_hz = 100.0
    delay_s = 0.31                   # pure delay (the model's delay term)
    delay_samples = 31
    group_delay_s = 0.61             # pure delay + the lag's own group delay
    group_delay_samples = 61
    bandwidth_hz = 0.74
    gyro_bias_dps = 0.52

    [identified.model]               # the fitted lag-plus-delay model
    kind = "moving_average"
    delay_s = 0.31
    window_s = 0.6

    [paper]                          # per-method parameters, free of the log's rate
    beta_rad_s = 1.0
    A1_deg2 = 0.5                    # variance of one tilt reading (per sensor update)
    q_angle_deg2_per_s = 9e-4        # gyro white noise as a density: q_angle = this * Ts
    q_bias_dps2_per_s = 9e-6         # rate random walk as a density: q_bias = this * Ts
    delay_s = 0.5                    # N = round(delay_s * rate) on each log
    at_bound = "A1_deg2 (lower)"     # tune: parameters that ended on their search bound
    note = "..."                     # tune: why the starting values were kept, held-out RMS

What a file, a log and the flags mean together is resolved in one place,
:func:`tiltlog.resolve.resolve_filter` (defaults < identification < the method's table < the
log's evidence < flags, with where each value came from). Delays are kept in seconds and noises as densities and
turned into per-sample values at each log's own base rate, so a file tuned at 100 Hz is right at
200 Hz. ``A1_deg2`` is the variance of one tilt reading: the filters fuse each fresh reading once
(``Log.tilt_new``), whatever the base rate, so it needs no conversion.

What a file carries and what each log shows afresh: the rig's properties travel (sensor model,
lever arm, gyro lag, the gyro's rail once seen); the log's own clipping is taken from the log
(:attr:`tiltlog.log.Log.gyro_saturation_dps`): a file never switches off the clipped-peak
rebuild of ``model`` on a log that clips. Bias and rate are the log's own anyway (the filters
estimate the bias; per-sample values derive from the log's rate).

Old files (per-method ``delay_samples``, ``q_angle_deg2``, ``q_bias_dps2``, which were per sample
of ``[identified] sample_rate_hz``) still load: they are converted with that rate.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Mapping

from tiltlog.errors import ParamsError
from tiltlog.filters import METHODS, FilterParams
from tiltlog.io.params_schema import check_method_table
from tiltlog.sysid.identification import Identified
from tiltlog.timebase import to_samples

__all__ = ["ParamSet", "Identified", "table_from_params", "params_from_table", "TABLE_KEYS",
           "NOTE_KEYS"]

_FILTER_FIELDS = {f.name for f in dataclasses.fields(FilterParams)}
#: Per-sample FilterParams fields -> their rate-free key in a file and the factor (x rate) to get there.
_PER_SAMPLE = {"delay_samples": "delay_s", "q_angle_deg2": "q_angle_deg2_per_s", "q_bias_dps2": "q_bias_dps2_per_s"}
#: The numeric keys of a method table in a params file (all free of the log's rate).
TABLE_KEYS = frozenset((_FILTER_FIELDS - set(_PER_SAMPLE)) | set(_PER_SAMPLE.values()))
#: Text keys ``tune`` writes into a method table for people (and the report).
NOTE_KEYS = ("at_bound", "note")


def table_from_params(p: FilterParams, sample_rate_hz: float, keys=None) -> dict:
    """A method table (rate-free keys) from per-sample parameters at ``sample_rate_hz``.

    ``keys``: the FilterParams fields to keep (default all). ``gyro_range_dps = inf`` (no rail
    seen) is never written: what is not seen must not switch off what the next log shows.
    """
    out = {}
    for k, v in p.to_dict().items():
        if keys is not None and k not in keys:
            continue
        if k == "gyro_range_dps" and not math.isfinite(v):
            continue
        if k == "delay_samples":
            out["delay_s"] = v / sample_rate_hz
        elif k in _PER_SAMPLE:
            out[_PER_SAMPLE[k]] = v * sample_rate_hz
        else:
            out[k] = v
    return out


def params_from_table(table: Mapping, sample_rate_hz: float) -> dict:
    """The FilterParams fields a rate-free method table gives on a log at ``sample_rate_hz``."""
    out = {}
    for k, v in table.items():
        if k == "delay_s":
            out["delay_samples"] = to_samples(v, sample_rate_hz)
        elif k == "q_angle_deg2_per_s":
            out["q_angle_deg2"] = float(v) / sample_rate_hz
        elif k == "q_bias_dps2_per_s":
            out["q_bias_dps2"] = float(v) / sample_rate_hz
        elif k in _FILTER_FIELDS:
            out[k] = v
    return out


def _upgrade(name: str, table: dict, rate_hz, where: str) -> dict:
    """An old per-sample method table -> rate-free keys (converted with the file's rate)."""
    old = [k for k in _PER_SAMPLE if k in table]
    if not old:
        return table
    both = [k for k in old if _PER_SAMPLE[k] in table]
    if both:
        raise ParamsError(f"{where}: [{name}] gives both {both[0]} and {_PER_SAMPLE[both[0]]}; keep one")
    if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
        raise ParamsError(
            f"{where}: [{name}] gives {', '.join(old)} per sample but the file has no [identified] sample_rate_hz "
            f"to convert with; write {', '.join(_PER_SAMPLE[k] for k in old)} instead"
        )
    out = {k: v for k, v in table.items() if k not in _PER_SAMPLE}
    for k in old:
        v = table[k]
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            raise ParamsError(f"{where}: [{name}] {k} must be a number, got {v!r}")
        out[_PER_SAMPLE[k]] = v / rate_hz if k == "delay_samples" else v * rate_hz
    return out


@dataclass(frozen=True)
class ParamSet:
    """The contents of a params file.

    Attributes
    ----------
    identified : Identified or None
        The ``[identified]`` table.
    methods : Mapping[str, Mapping[str, float]]
        Per-method tables of :class:`~tiltlog.filters.FilterParams` fields (partial).
        Per-method tables of rate-free keys (:data:`TABLE_KEYS`: ``delay_s``,
        ``q_angle_deg2_per_s``, ... ; partial); old per-sample keys are converted on reading.
    recommended : str or None
        The method ``tune`` recommends.
    source : str
        The file it was read from.
    notes : Mapping[str, Mapping[str, str]]
        Per method, what ``tune`` wrote for people (:data:`NOTE_KEYS`): parameters that ended on
        their search bound, why the starting values were kept.
    """

    identified: Identified | None = None
    methods: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    recommended: str | None = None
    source: str = ""
    notes: Mapping[str, Mapping[str, str]] = field(default_factory=dict)

    @classmethod
    def from_tables(cls, tables: Mapping, source: str = "") -> "ParamSet":
        """Build from the dict :func:`tiltlog.io.params_file.read_params` returns."""
        known = {"identified", "recommended", *METHODS}
        unknown = sorted(set(tables) - known)
        if unknown:
            raise ParamsError(f"{source or 'params'}: unknown table(s) {unknown}; expected [identified] or a method of {list(METHODS)}")
        where = source or "params"
        identified = Identified.from_table(tables["identified"], where) if "identified" in tables else None
        rate_hz = dict(tables.get("identified") or {}).get("sample_rate_hz")
        methods, notes = {}, {}
        for name in METHODS:
            if name in tables:
                check_method_table(name, tables[name], where)
                t = dict(tables[name])
                note = {k: t.pop(k) for k in NOTE_KEYS if k in t}
                if any(not isinstance(v, str) for v in note.values()):
                    raise ParamsError(f"{where}: [{name}] {', '.join(note)} must be text")
                bad = sorted(set(t) - TABLE_KEYS - set(_PER_SAMPLE))
                if bad:
                    raise ParamsError(f"{where}: [{name}] has unknown key(s) {bad}; expected some of {sorted(TABLE_KEYS)}")
                t = _upgrade(name, t, rate_hz, where)
                try:
                    FilterParams.from_dict(params_from_table(t, 100.0))  # validate values now, with a clear message
                except (TypeError, ValueError) as exc:
                    raise ParamsError(f"{where}: [{name}] {exc}") from None
                methods[name] = t
                if note:
                    notes[name] = note
        rec = tables.get("recommended")
        if rec is not None and rec not in METHODS:
            raise ParamsError(f"{where}: recommended = {rec!r} is not a method of {list(METHODS)}")
        return cls(identified=identified, methods=methods, recommended=rec, source=source, notes=notes)

    def to_tables(self) -> dict:
        """The dict :func:`tiltlog.io.params_file.write_params` writes."""
        out: dict = {}
        if self.recommended is not None:
            out["recommended"] = self.recommended
        if self.identified is not None:
            fig = {k: v for k, v in self.identified.figures.items() if isinstance(v, (int, float, str, bool))}
            # What the identification knew travels with it (report --params weighs it against the new log)
            fig.update(_evidence(self.identified.figures))
            # The delays derive from the model; written for people, read back from the model.
            fig["delay_s"] = self.identified.delay_s
            fig["group_delay_s"] = self.identified.group_delay_s
            fig["model"] = self.identified.sensor.to_dict()
            out["identified"] = fig
        for name, table in self.methods.items():
            out[name] = {**dict(table), **dict(self.notes.get(name, {}))}
        return out


def _evidence(figures: Mapping) -> dict:
    """The identification's excited band and 90 % intervals as a file keeps them (numbers only; NaN unknown)."""
    def nums(v):
        return [math.nan if x is None else float(x) for x in v]

    out: dict = {}
    band = figures.get("excited_band_hz")
    if isinstance(band, (list, tuple)) and len(band) == 2:
        out["excited_band_hz"] = nums(band)
    iv = figures.get("intervals")
    if isinstance(iv, Mapping) and iv:
        out["intervals"] = {str(k): nums(r) for k, r in iv.items() if isinstance(r, (list, tuple)) and len(r) == 2}
    return out
