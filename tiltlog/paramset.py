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

    [paper]                          # per-method filter parameters (FilterParams fields)
    beta_rad_s = 1.0
    A1_deg2 = 0.5

Resolution for a log, lowest to highest precedence: data-driven defaults
(:func:`tiltlog.filters.default_params`, delay from the identification), the method's table,
explicit overrides (command-line flags). Delays are kept in seconds in ``[identified]`` and
turned into samples of each log's own base rate.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Mapping

from tiltlog.errors import ParamsError
from tiltlog.filters import METHODS, FilterParams, default_params
from tiltlog.log import Log
from tiltlog.sysid.model import SensorModel

__all__ = ["ParamSet", "Identified", "resolve_params"]

_FILTER_FIELDS = {f.name for f in dataclasses.fields(FilterParams)}


@dataclass(frozen=True)
class Identified:
    """What the filters need from an identification: the sensor model (its delays derive from it).

    Attributes
    ----------
    sensor : SensorModel
        The lag-plus-delay model; ``sensor.delay_s`` is the pure delay.
    figures : Mapping
        The other figures of the identification (``identify --json``), kept for reports.
    """

    sensor: SensorModel
    figures: Mapping[str, object] = field(default_factory=dict)

    @property
    def delay_s(self) -> float:
        """Pure delay in seconds."""
        return float(self.sensor.delay_s)

    @property
    def group_delay_s(self) -> float:
        """Group delay at low frequency in seconds (pure delay + the lag's own group delay)."""
        return float(self.sensor.group_delay_s)

    @property
    def gyro_lag_s(self) -> float:
        """The gyro's identified first-order lag in seconds (0 when unknown)."""
        v = self.figures.get("gyro_lag_s")
        return float(v) if isinstance(v, (int, float)) and math.isfinite(v) and v > 0 else 0.0

    @property
    def gyro_range_dps(self) -> float:
        """The gyro's identified clipping level in deg/s (inf when it never clipped)."""
        v = self.figures.get("gyro_saturation_dps")
        return float(v) if isinstance(v, (int, float)) and math.isfinite(v) and v > 0 else math.inf

    @property
    def gyro_scale(self) -> float:
        """What ``model`` divides the gyro by: the identified scale when 1 lies outside its 90 % interval,
        else 1 (also for files written before the scale was identified)."""
        from tiltlog.sysid.gyro_scale import GyroScale

        f = self.figures
        try:
            g = GyroScale(float(f["gyro_scale"]), (float(f["gyro_scale_low"]), float(f["gyro_scale_high"])))
        except (KeyError, TypeError, ValueError):
            return 1.0
        return g.correction if math.isfinite(g.scale) and g.scale > 0 else 1.0

    def delay_samples(self, sample_rate_hz: float) -> int:
        """Pure delay N in samples of ``sample_rate_hz``."""
        return int(round(self.delay_s * sample_rate_hz))

    def group_delay_samples(self, sample_rate_hz: float) -> int:
        """Group delay in samples of ``sample_rate_hz`` (what the delay-only filters compensate)."""
        return int(round(self.group_delay_s * sample_rate_hz))

    @classmethod
    def from_identification(cls, ident) -> "Identified":
        """From a :class:`tiltlog.sysid.identify.Identification`."""
        return cls(sensor=ident.model, figures=ident.to_dict())

    @classmethod
    def from_table(cls, table: Mapping) -> "Identified":
        """From the ``[identified]`` table of a params file (its ``model`` sub-table decides)."""
        try:
            model = dict(table["model"])
            model.setdefault("delay_s", table["delay_s"])
            sensor = SensorModel.from_dict(model)
        except (KeyError, TypeError, ValueError) as exc:
            raise ParamsError(f"[identified] table is incomplete or invalid ({exc}); re-run `tiltlog identify -o`") from None
        values = [sensor.delay_s, *sensor.params().values()]
        if not all(math.isfinite(v) and v >= 0 for v in values):
            raise ParamsError(f"[identified.model] values must be finite and >= 0, got {sensor.to_dict()}")
        return cls(sensor=sensor, figures=dict(table))


@dataclass(frozen=True)
class ParamSet:
    """The contents of a params file.

    Attributes
    ----------
    identified : Identified or None
        The ``[identified]`` table.
    methods : Mapping[str, Mapping[str, float]]
        Per-method tables of :class:`~tiltlog.filters.FilterParams` fields (partial).
    recommended : str or None
        The method ``tune`` recommends.
    source : str
        The file it was read from.
    """

    identified: Identified | None = None
    methods: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    recommended: str | None = None
    source: str = ""

    @classmethod
    def from_tables(cls, tables: Mapping, source: str = "") -> "ParamSet":
        """Build from the dict :func:`tiltlog.io.params.read_params` returns."""
        known = {"identified", "recommended", *METHODS}
        unknown = sorted(set(tables) - known)
        if unknown:
            raise ParamsError(f"{source or 'params'}: unknown table(s) {unknown}; expected [identified] or a method of {list(METHODS)}")
        identified = Identified.from_table(tables["identified"]) if "identified" in tables else None
        methods = {}
        for name in METHODS:
            if name in tables:
                t = dict(tables[name])
                bad = sorted(set(t) - _FILTER_FIELDS)
                if bad:
                    raise ParamsError(f"{source or 'params'}: [{name}] has unknown key(s) {bad}; expected some of {sorted(_FILTER_FIELDS)}")
                FilterParams.from_dict(t)  # validate values now, with a clear message
                methods[name] = t
        rec = tables.get("recommended")
        if rec is not None and rec not in METHODS:
            raise ParamsError(f"{source or 'params'}: recommended = {rec!r} is not a method of {list(METHODS)}")
        return cls(identified=identified, methods=methods, recommended=rec, source=source)

    def to_tables(self) -> dict:
        """The dict :func:`tiltlog.io.params.write_params` writes."""
        out: dict = {}
        if self.recommended is not None:
            out["recommended"] = self.recommended
        if self.identified is not None:
            fig = {k: v for k, v in self.identified.figures.items() if isinstance(v, (int, float, str, bool))}
            # The delays derive from the model; written for people, read back from the model.
            fig["delay_s"] = self.identified.delay_s
            fig["group_delay_s"] = self.identified.group_delay_s
            fig["model"] = self.identified.sensor.to_dict()
            out["identified"] = fig
        for name, table in self.methods.items():
            out[name] = dict(table)
        return out


def resolve_params(
    method: str,
    log: Log,
    identified: Identified | None,
    paramset: ParamSet | None = None,
    overrides: Mapping[str, float] | None = None,
) -> FilterParams:
    """The parameters ``method`` runs with on ``log``: defaults < params-file table < overrides.

    The delay-only methods get the identified *group* delay in samples of the log's rate as their
    ``delay_samples`` default; ``model`` uses the sensor model's pure delay itself, and also
    compensates the identified gyro lag (``gyro_lag_s``), rebuilds the peaks where the gyro
    clipped at its identified saturation (``gyro_range_dps``) and divides out the identified gyro
    scale when it differs from 1 beyond its interval (``gyro_scale``); the paper's methods model none,
    so their defaults stay 0 and inf.
    """
    delay = identified.group_delay_samples(log.sample_rate_hz) if identified is not None else None
    sensor = identified.sensor if identified is not None else None
    base = default_params(log, sensor, delay_samples=delay)
    merged = base.to_dict()
    if method == "model" and identified is not None:
        merged["gyro_lag_s"] = identified.gyro_lag_s
        merged["gyro_range_dps"] = identified.gyro_range_dps
        merged["gyro_scale"] = identified.gyro_scale
    if paramset is not None and method in paramset.methods:
        merged.update(paramset.methods[method])
    if overrides:
        merged.update({k: v for k, v in overrides.items() if v is not None})
    return FilterParams.from_dict(merged)
