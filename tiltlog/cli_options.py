"""Option types of the ``tiltlog`` commands: ranges for numeric options (the limits a log sets are
:func:`tiltlog.commands.session.check_against_log`), the channel options every command that reads a log
shares, the parsing of ``--delay`` / ``--methods``, the ``simulate`` options (one per
:class:`~tiltlog.simulate.RigConfig` field).

A bad value is a one-line error that names the option (click's ``BadParameter``, turned into one
line by :mod:`tiltlog.cli`).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import click

from tiltlog.io.align import MIN_RATE_HZ
from tiltlog.io.params_schema import METHOD, Field
from tiltlog.methods import METHODS

__all__ = ["Number", "filter_option", "MAX_RATE_HZ", "POSITIVE", "NONNEGATIVE", "POSITIVE_OR_INF",
           "channel_options", "log_options", "parse_delay", "parse_report_methods", "parse_tune_methods",
           "simulate_options", "choices"]


class Number(click.ParamType):
    """A float option with a range: NaN is refused, inf only where it means something.

    Parameters
    ----------
    low : float
        Lower bound.
    open_low : bool
        ``value > low`` (else ``>=``).
    allow_inf : bool
        Accept ``inf`` (e.g. ``--A2 inf``, ``--gyro-range inf``).
    high : float
        Upper bound (inclusive).
    field : Field, optional
        The params file's field of the same quantity (:mod:`tiltlog.io.params_schema`): its physical range
        and words (see :meth:`of`).
    """

    name = "number"

    def __init__(self, low: float = 0.0, open_low: bool = True, allow_inf: bool = False,
                 high: float = float("inf"), field: Field | None = None) -> None:
        self.low, self.open_low, self.allow_inf, self.high = low, open_low, allow_inf, high
        self.field = field

    @classmethod
    def of(cls, field: Field) -> "Number":
        """The option type of a quantity a params file also holds: the same physical range, said the same way."""
        return cls(field.low, open_low=field.open_low, allow_inf=field.inf_ok, high=field.high, field=field)

    def convert(self, value, param, ctx):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            x = float(value)
        else:
            try:
                x = float(str(value).strip())
            except ValueError:
                self.fail(f"{value!r} is not a number", param, ctx)
        if self.field is not None:
            why = self.field.problem(x)
            if why is not None:
                what = f" ({self.field.what})" if self.field.what else ""
                self.fail(f"{value}: {why}{what}", param, ctx)
            return x
        if math.isnan(x):
            self.fail("must be a number, not nan", param, ctx)
        if math.isinf(x) and not (self.allow_inf and x > 0):
            self.fail(f"must be finite, not {value}", param, ctx)
        if (x <= self.low) if self.open_low else (x < self.low):
            self.fail(f"must be {'>' if self.open_low else '>='} {self.low:g}, not {value}", param, ctx)
        if x > self.high:
            self.fail(f"must be <= {self.high:g}, not {value}", param, ctx)
        return x


#: The highest ``--rate``: far above any tilt rig, low enough that a grid cannot exhaust memory
#: on an hour-long log by accident.
MAX_RATE_HZ = 100_000.0
POSITIVE = Number(0.0, open_low=True)
NONNEGATIVE = Number(0.0, open_low=False)
POSITIVE_OR_INF = Number(0.0, open_low=True, allow_inf=True)


def filter_option(key: str, finite: bool = False) -> Number:
    """The option type of the :class:`~tiltlog.filters.FilterParams` field ``key`` (``--gyro-range``:
    ``gyro_range_dps``), with the physical range a params file's method table has for it (``finite``: without
    the ``inf`` that means "none")."""
    f = METHOD[key]
    return Number.of(dataclasses.replace(f, inf_ok=False) if finite else f)


def channel_options(func):
    """The channel-spec options (``--map``, ``--unit``, ``--rate``, ``--time-source``, ``--decimal``), passed raw
    as ``channels``."""

    @click.option(
        "--map",
        "map_items",
        multiple=True,
        metavar="CHANNEL=SOURCE",
        help="Where a channel comes from: a CSV column or an MCAP TOPIC.FIELD.PATH "
        "(e.g. gyro=/imu/data.angular_velocity.y). CHANNEL: time, tilt, gyro, encoder. Repeatable.",
    )
    @click.option(
        "--unit",
        "unit_items",
        multiple=True,
        metavar="CHANNEL=UNIT",
        help="Unit of a channel in the file: deg, rad, deg/s, rad/s, s, ms, us, ns, lsb:S (raw counts, S LSB per "
        "deg/s: gyro=lsb:131), counts:N (N per turn: encoder=counts:4096); a leading '-' flips the sign "
        "(gyro=-rad/s). Repeatable.",
    )
    @click.option("--rate", "rate_hz", type=Number(MIN_RATE_HZ, open_low=False, high=MAX_RATE_HZ), default=None,
                  help=f"Base rate in Hz, {MIN_RATE_HZ:g} to {MAX_RATE_HZ:g} (default: the gyro's rate).")
    @click.option(
        "--time-source",
        type=click.Choice(["header", "log", "publish"]),
        default=None,
        help="MCAP timestamps: header.stamp (default when present), log time or publish time.",
    )
    @click.option("--decimal", type=click.Choice([".", ","]), default=None,
                  help="CSV decimal mark (default: detected; ',' needs ';' or tab separators).")
    @click.option("--skip-rows", "skip_rows", type=click.IntRange(min=0), default=None, metavar="N",
                  help="CSV: the first N lines are not the table (default: boot text before the header is found "
                       "and skipped, with a warning).")
    @functools.wraps(func)
    def wrapper(*args, map_items, unit_items, rate_hz, time_source, decimal, skip_rows, **kwargs):
        kwargs["channels"] = {"map": list(map_items), "unit": list(unit_items), "rate_hz": rate_hz,
                              "time_source": time_source, "decimal": decimal}
        if skip_rows is not None:
            kwargs["channels"]["skip_rows"] = skip_rows
        return func(*args, **kwargs)

    return wrapper


def log_options(func):
    """The channel-spec options every command that reads a log takes; the command gets ``load``, a
    :class:`~tiltlog.commands.session.Loader`."""
    from tiltlog.commands.session import Loader

    @channel_options
    @functools.wraps(func)
    def wrapper(*args, channels, **kwargs):
        load = Loader(tuple(channels["map"]), tuple(channels["unit"]), channels["rate_hz"], channels["time_source"],
                      channels.get("decimal"), channels.get("skip_rows"))
        load.spec()  # a bad option fails before any file is read
        kwargs["load"] = load
        return func(*args, **kwargs)

    return wrapper


def parse_delay(value: str | None):
    """``--delay``: a whole number of samples >= 0, or ``auto``."""
    if value is None or value == "auto":
        return value
    try:
        n = int(value)
    except ValueError:
        raise click.BadParameter(f"must be a whole number of samples >= 0 or 'auto', not {value!r}",
                                 param_hint="--delay") from None
    if n < 0:
        raise click.BadParameter(f"must be >= 0, not {n}", param_hint="--delay")
    return n


def parse_report_methods(text: str | None) -> tuple[str, ...]:
    """``report --methods a,b``: the methods to run, the "before" references ``tilt`` and ``gyro`` first."""
    if text is None:
        return METHODS
    names = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in names if m not in METHODS]
    if bad or not names:
        raise click.BadParameter(f"unknown method(s) {bad}; choose from {', '.join(METHODS)}", param_hint="--methods")
    # tilt and gyro are the "before" references every table and figure needs.
    return tuple(dict.fromkeys(["tilt", "gyro", *names]))


def parse_tune_methods(text: str | None) -> tuple[str, ...] | None:
    """``tune --methods a,b``: the methods to tune (None: the default)."""
    names = None if text is None else tuple(m.strip() for m in text.split(",") if m.strip())
    if names is not None:
        if not names or not set(names) <= set(METHODS):
            raise click.BadParameter(f"methods are {', '.join(METHODS)}; got {', '.join(names) or 'none'}",
                                     param_hint="--methods")
    return names


def choices(names) -> str:
    """``a, b or c``: the methods a help text lists (from the registry)."""
    names = list(names)
    return ", ".join(names[:-1]) + " or " + names[-1]


def simulate_options(func):
    """One option per :class:`~tiltlog.simulate.RigConfig` field but ``profile`` (None: the field's default)."""
    import dataclasses

    # config only (not the simulator package): keeps `import tiltlog.cli` light.
    from tiltlog.simulate.config import TILT_FILTERS, RigConfig

    for f in reversed([f for f in dataclasses.fields(RigConfig) if f.name != "profile"]):
        default = f.default
        typ = {"int": int, "float": float, "str": str}.get(type(default).__name__, float)
        if f.name == "tilt_filter":
            typ = click.Choice(TILT_FILTERS)
        func = click.option(
            "--" + f.name.replace("_", "-"), f.name, type=typ, default=None,
            help=f"RigConfig.{f.name} (default {default!r}; see tiltlog.simulate.RigConfig).",
        )(func)
    return func
