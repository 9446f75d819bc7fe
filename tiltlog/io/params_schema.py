"""What a parameter file may hold: one :class:`Field` (type, finite, physical range) per known key.

``params.toml`` is read by people's editors as well as by tiltlog, and its numbers reach the filters,
the C export and the report unchanged; so every value is checked where the file is read
(:func:`tiltlog.io.params_file.read_params`, :meth:`tiltlog.paramset.ParamSet.from_tables`,
:meth:`tiltlog.sysid.identification.Identified.from_table`), against the range a real rig can have:
a tilt sensor's delay or lag of at most a minute, a gyro's own lag of at most a second, a rail
between 1 and 1e6 deg/s, a gyro that reads 0.01-100x the true rate (beyond that its unit is wrong),
a lever arm of at most ~10 m. A value outside is a :class:`~tiltlog.errors.ParamsError` naming the
file, the table, the key, the value and the range, e.g.::

    p.toml: [identified.model] window_s = 1e+300: must be a duration of 0 to 60 s (a tilt sensor's lag)

Keys the schema does not know are left to the readers (a method table refuses them; ``[identified]``
keeps them for people). The command-line options of the same quantities take their ranges from
here (:data:`METHOD`, :func:`tiltlog.cli_options.field_option_type`): one range per idea.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Mapping

from tiltlog.errors import ParamsError

__all__ = ["Field", "IDENTIFIED", "MODEL", "METHOD", "MODEL_KINDS", "check_identified", "check_method_table",
           "check_tables"]

#: The sensor-model families (:data:`tiltlog.sysid.model.MODEL_KINDS`; a test keeps the two equal).
MODEL_KINDS = ("first_order", "second_order", "moving_average", "none")


@dataclass(frozen=True)
class Field:
    """One key of a parameter table.

    Attributes
    ----------
    kind : str
        ``"number"`` (int or float), ``"int"`` (a whole number), ``"text"``, ``"bool"``, ``"pair"`` (two
        numbers ``[low, high]``, low <= high), ``"texts"`` (a list of text) or ``"numbers"`` (a table of
        numbers by name).
    low, high : float
        The physical range (inclusive; ``open_low``: ``> low``). For a pair, each end.
    open_low : bool
        ``value > low`` rather than ``>=``.
    inf_ok : bool
        ``+inf`` allowed (it means "none": no rail, no lag, no A2).
    nan_ok : bool
        NaN allowed (an unknown end of an interval, as tiltlog writes it).
    what : str
        The quantity, for the message ("a tilt sensor's delay").
    unit : str
        Its unit, for the message (``s``, ``Hz``, ``deg/s``).
    choices : tuple of str
        Allowed texts (empty: any).
    """

    kind: str
    low: float = -math.inf
    high: float = math.inf
    open_low: bool = False
    inf_ok: bool = False
    nan_ok: bool = False
    what: str = ""
    choices: tuple[str, ...] = ()
    unit: str = ""

    def range_text(self) -> str:
        """The range in words, e.g. ``0 to 60 s``, ``above 0 up to 1e+05 rad/s``, ``1 to 1e+06 deg/s, or inf``."""
        unit = f" {self.unit}" if self.unit else ""
        lo = f"above {self.low:g}" if self.open_low else f"{self.low:g}"
        if math.isinf(self.high):
            text = (lo if self.open_low else f">= {self.low:g}") + unit if math.isfinite(self.low) else "finite"
        elif math.isinf(self.low):
            text = f"at most {self.high:g}{unit}"
        else:
            text = f"{lo}{' up' if self.open_low else ''} to {self.high:g}{unit}"
        return text + (", or inf" if self.inf_ok else "")

    def problem(self, v) -> str | None:
        """Why ``v`` is not a value of this field (None when it is)."""
        if self.kind == "text":
            if not isinstance(v, str):
                return f"must be text, not {_type(v)}"
            if self.choices and v not in self.choices:
                return f"must be one of {', '.join(map(repr, self.choices))}"
            return None
        if self.kind == "bool":
            return None if isinstance(v, bool) else f"must be true or false, not {_type(v)}"
        if self.kind == "records":
            ok = isinstance(v, (list, tuple)) and all(isinstance(x, Mapping) for x in v)
            return None if ok else "must be a list of tables"
        if self.kind == "texts":
            ok = isinstance(v, (list, tuple)) and all(isinstance(x, str) for x in v)
            return None if ok else "must be a list of text"
        if self.kind == "numbers":
            if not isinstance(v, Mapping):
                return f"must be a table of numbers, not {_type(v)}"
            for k, x in v.items():
                if x is not None and (why := self._number(x)) is not None:
                    return f"{k}: {why}"
            return None
        if self.kind == "pair":
            if not isinstance(v, (list, tuple)) or len(v) != 2:
                return f"must be two numbers [low, high], not {_short(v)}"
            ends = list(v)
            for x in ends:
                if x is not None and (why := self._number(x)) is not None:
                    return why
            lo, hi = (math.nan if x is None else float(x) for x in ends)
            if lo > hi:
                return "must be [low, high] with low <= high"
            return None
        return self._number(v)

    def _number(self, v) -> str | None:
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            return f"must be a number, not {_type(v)}"
        x = float(v)
        if self.kind == "int" and not (math.isfinite(x) and x == int(x)):
            return "must be a whole number"
        if math.isnan(x):
            return None if self.nan_ok else f"must be {self.range_text()}, not nan"
        if math.isinf(x):
            return None if self.inf_ok and x > 0 else f"must be {self.range_text()}"
        if (x <= self.low) if self.open_low else (x < self.low):
            return f"must be {self.range_text()}"
        if x > self.high:
            return f"must be {self.range_text()}"
        return None


def _type(v) -> str:
    return {str: "text", bool: "true/false", list: "an array", dict: "a table"}.get(type(v), type(v).__name__)


def _short(v) -> str:
    s = repr(v)
    return s if len(s) <= 40 else s[:37] + "..."


def _duration(what: str, high: float = 60.0, open_low: bool = False) -> Field:
    return Field("number", 0.0, high, open_low=open_low, what=what, unit="s")


_FRACTION = Field("number", 0.0, 1.0, what="a fraction")
_GYRO_DPS = Field("number", -1e6, 1e6, what="no gyro reads beyond 1e6 deg/s", unit="deg/s")
_SCALE = Field("number", 0.01, 100.0, what="a gyro's reading over the true rate; beyond, its unit is wrong: "
                                           "--unit gyro=...")
_RAIL = Field("number", 1.0, 1e6, inf_ok=True, what="a gyro's rail; inf: none", unit="deg/s")
_GYRO_LAG = _duration("a gyro's own first-order lag", high=1.0)
_DELAY = _duration("a tilt sensor's delay")
_RATE = Field("number", 0.01, 1e6, what="a sample rate", unit="Hz")
_BAND = Field("pair", 0.0, 1e6, what="a frequency band", unit="Hz")
_COUNT = Field("int", 0.0, 1e12, what="a number of samples")

#: The ``[identified]`` table (``identify --json`` keys). ``model`` and ``intervals`` are its sub-tables.
IDENTIFIED: dict[str, Field] = {
    "sample_rate_hz": _RATE,
    "reference": Field("text", what="what the sensor was identified against"),
    "delay_s": _DELAY,
    "delay_samples": _COUNT,
    "group_delay_s": _duration("a tilt sensor's group delay", high=120.0),
    "group_delay_samples": _COUNT,
    "bandwidth_hz": Field("number", 0.0, 1e6, open_low=True, inf_ok=True, what="a tilt sensor's bandwidth",
                          unit="Hz"),
    "gyro_bias_dps": _GYRO_DPS,
    "gyro_saturation_fraction": _FRACTION,
    "quality": _FRACTION,
    "gyro_scale": _SCALE,
    "gyro_scale_low": _SCALE,
    "gyro_scale_high": _SCALE,
    "gyro_scale_correction": _SCALE,
    "correlation_delay_s": _DELAY,
    "correlation_quality": Field("number", -1.0, 1.0, what="a correlation"),
    "gain": Field("number", what="the tilt's static gain"),
    "band_hz": _BAND,
    "gyro_bias_rest_dps": _GYRO_DPS,
    "gyro_bias_source": Field("text"),
    "gyro_rest_fraction": _FRACTION,
    "gyro_saturation_dps": _RAIL,
    "gyro_sign_ok": Field("bool"),
    "gyro_unit_ratio": Field("number", -1e6, 1e6, what="the gyro's rate against the reference's"),
    "gyro_lag_s": _GYRO_LAG,
    "time_domain_residual_deg": Field("number", 0.0, 1e6, what="a residual", unit="deg"),
    "excited_band_hz": _BAND,
    "interval_level": Field("number", 0.0, 1.0, open_low=True, what="a confidence level"),
    "family_held_out_sse_deg2": Field("numbers", 0.0, what="squared errors", unit="deg^2"),
    "family_equivalent": Field("texts"),
    "family_plausible": Field("texts"),
    "family_chosen_by": Field("text"),
    "delay_lag_warning": Field("text"),
    "warnings": Field("texts"),
    "findings": Field("records", what="the identification's findings"),
    "n_logs": Field("int", 1.0, 1e6, what="a number of logs"),
}

#: The ``[identified.model]`` sub-table (:class:`tiltlog.sysid.model.SensorModel`).
MODEL: dict[str, Field] = {
    "kind": Field("text", choices=MODEL_KINDS),
    "delay_s": _DELAY,
    "tau_s": _duration("a tilt sensor's lag time constant"),
    "window_s": _duration("a tilt sensor's moving-average window"),
    "f0_hz": Field("number", 0.0, 1e4, open_low=True, what="a natural frequency", unit="Hz"),
    "zeta": Field("number", 0.0, 100.0, what="a damping ratio"),
    "accel_s2": Field("number", 0.0, 1.0, what="r / g: an accelerometer at most ~10 m from the pivot", unit="s^2"),
}

#: A method table (rate-free keys, :data:`tiltlog.paramset.TABLE_KEYS`, plus the old per-sample ones).
METHOD: dict[str, Field] = {
    "beta_rad_s": Field("number", 0.0, 1e5, open_low=True, what="a crossover frequency", unit="rad/s"),
    "A1_deg2": Field("number", 0.0, 1e4, open_low=True, what="a tilt reading's variance", unit="deg^2"),
    "A2_deg2": Field("number", 0.0, 1e4, open_low=True, inf_ok=True, what="a variance; inf: none", unit="deg^2"),
    "q_angle_deg2_per_s": Field("number", 0.0, 1e4, what="a gyro noise density", unit="(deg/s)^2/Hz"),
    "q_bias_dps2_per_s": Field("number", 0.0, 1e4, what="a rate random walk", unit="(deg/s)^2/s"),
    "delay_s": _DELAY,
    "p0_bias_dps2": Field("number", 0.0, 1e6, what="a bias variance", unit="(deg/s)^2"),
    "gyro_lag_s": _GYRO_LAG,
    "gyro_range_dps": _RAIL,
    "gyro_scale": _SCALE,
    # old per-sample keys (converted on reading)
    "delay_samples": _COUNT,
    "q_angle_deg2": Field("number", 0.0, 1e4, what="a per-sample variance", unit="deg^2"),
    "q_bias_dps2": Field("number", 0.0, 1e4, what="a per-sample variance", unit="(deg/s)^2"),
    # what tune writes for people
    "at_bound": Field("text"),
    "note": Field("text"),
}

#: An ``[identified.intervals]`` entry: a 90 % interval, NaN for an end not known.
INTERVAL = Field("pair", nan_ok=True, what="a 90 % interval")


def _fail(where: str, table: str, key: str, v, why: str, f: Field) -> ParamsError:
    what = f" ({f.what})" if f.what else ""
    return ParamsError(f"{where}: [{table}] {key} = {_show(v)}: {why}{what}")


def _show(v) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else f"{v:g}")
    if isinstance(v, bool):
        return "true" if v else "false"
    return _short(v)


def _check(where: str, table: str, fields: Mapping[str, Field], values: Mapping, none_ok: bool) -> None:
    for key, v in values.items():
        f = fields.get(key)
        if f is None or (v is None and none_ok):
            continue
        why = f.problem(v)
        if why is not None:
            raise _fail(where, table, key, v, why, f)


def check_identified(table, where: str = "params") -> None:
    """Check an ``[identified]`` table (or an ``identify --json`` object, whose ``None`` means unknown).

    Raises
    ------
    ParamsError
        Naming ``where`` (the file), the table, the key, the value and its physical range.
    """
    if not isinstance(table, Mapping):
        raise ParamsError(f"{where}: [identified] must be a table, not {_type(table)}")
    _check(where, "identified", IDENTIFIED, table, none_ok=True)
    model = table.get("model")
    if model is not None:
        if not isinstance(model, Mapping):
            raise ParamsError(f"{where}: [identified] model must be a table ([identified.model]), not {_type(model)}")
        _check(where, "identified.model", MODEL, model, none_ok=False)
    iv = table.get("intervals")
    if iv is not None:
        if not isinstance(iv, Mapping):
            raise ParamsError(f"{where}: [identified] intervals must be a table, not {_type(iv)}")
        _check(where, "identified.intervals", {k: INTERVAL for k in iv}, iv, none_ok=True)


def check_method_table(name: str, table, where: str = "params") -> None:
    """Check a method table ``[name]``: every known key's type and physical range (see :data:`METHOD`).

    Raises
    ------
    ParamsError
        Naming ``where``, ``[name]``, the key, the value and its range.
    """
    if not isinstance(table, Mapping):
        raise ParamsError(f"{where}: [{name}] must be a table, not {_type(table)}")
    _check(where, name, METHOD, table, none_ok=False)


def check_tables(tables: Mapping, where: str) -> None:
    """Check every table of a parsed parameter file: ``[identified]`` and the method tables.

    Raises
    ------
    ParamsError
        The first value that is of the wrong type, not finite or outside its physical range.
    """
    for name, table in tables.items():
        if isinstance(table, str):
            continue
        if name == "identified":
            check_identified(table, where)
        else:
            check_method_table(name, table, where)
