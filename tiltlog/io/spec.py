"""Channel specifications: ``--map CHANNEL=SOURCE``, ``--unit CHANNEL=UNIT`` and unit conversion.

A :class:`ChannelSpec` says where each channel comes from (a CSV column or an
MCAP ``TOPIC.FIELD.PATH``) and in which unit it was recorded. Everything not
given explicitly is discovered from names: columns called ``t``/``time``,
``tilt``, ``gyro``, ``encoder``/``enc``, ``truth`` (case-insensitive), also with
a unit suffix (``time_ms``, ``t_us``, ``gyro_dps``, ``gyro_rad_s``, ``enc_deg``,
``tilt_rad`` ...), the suffix giving the unit.

Units a user may name: ``deg``, ``rad`` (angles), ``deg/s``, ``rad/s`` (rates),
``s``, ``ms``, ``us``, ``ns`` (time), and raw sensor counts with their sensitivity:
``lsb:S`` for a rate read as counts, S LSB per deg/s (``gyro=lsb:131``: an MPU-6050 at +-250 deg/s),
``counts:N`` for an angle read as counts, N counts per turn (``encoder=counts:4096``). A leading ``-``
flips the sign (``gyro=-rad/s``, ``gyro=-lsb:131``). Internal units are s, deg and deg/s.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from tiltlog.errors import ChannelNotFound, UnitError

__all__ = [
    "SPEC_CHANNELS",
    "ChannelSpec",
    "parse_spec",
    "parse_unit",
    "unit_factor",
    "unit_kind",
    "to_internal",
    "unit_from_name",
    "match_channel",
    "discover_columns",
    "column_listing",
]

#: Channels a spec can name (``time`` is the CSV time column).
SPEC_CHANNELS = ("time", "tilt", "gyro", "encoder", "truth")

#: Unit -> (kind, factor to the internal unit of that kind).
_UNITS = {
    "deg": ("angle", 1.0),
    "rad": ("angle", 180.0 / math.pi),
    "deg/s": ("rate", 1.0),
    "rad/s": ("rate", 180.0 / math.pi),
    "s": ("time", 1.0),
    "ms": ("time", 1e-3),
    "us": ("time", 1e-6),
    "ns": ("time", 1e-9),
}
_ALIASES = {"µs": "us", "dps": "deg/s", "degps": "deg/s", "deg_s": "deg/s", "rad_s": "rad/s",
            "rads": "rad/s", "radps": "rad/s", "sec": "s", "°": "deg", "°/s": "deg/s"}
#: Raw counts with a sensitivity: ``lsb:S`` (S LSB per deg/s, a rate), ``counts:N`` (N counts per turn, an angle).
_COUNTS = {"lsb": ("rate", lambda s: 1.0 / s), "counts": ("angle", lambda n: 360.0 / n)}
_COUNT_RE = re.compile(r"^(lsb|counts)\s*:\s*([0-9]*\.?[0-9]+(?:e[+-]?[0-9]+)?)$")
_KIND = {"time": "time", "tilt": "angle", "gyro": "rate", "encoder": "angle", "truth": "angle"}
_DEFAULT_UNIT = {"tilt": "deg", "gyro": "deg/s", "encoder": "deg", "truth": "deg"}

#: Base names per channel (lower case) and name suffixes -> unit.
_BASE_NAMES = {
    "time": ("t", "time", "timestamp"),
    "tilt": ("tilt",),
    "gyro": ("gyro",),
    "encoder": ("encoder", "enc"),
    "truth": ("truth",),
}
_BASE_CHANNEL = {base: channel for channel, bases in _BASE_NAMES.items() for base in bases}
#: Whole names a logger commonly writes (Arduino ``millis()`` / ``micros()``, an IMU's ``gx``/``gy``/``gz``, an
#: encoder's raw ``encoder_counts``) -> (channel, unit). ``"counts"`` says "counts, per turn unknown": the
#: reader asks for ``--unit encoder=counts:N``. Several gyro axes are the ambiguity error.
_WHOLE_NAMES = {
    "ms": ("time", "ms"), "millis": ("time", "ms"), "us": ("time", "us"), "micros": ("time", "us"),
    "gx": ("gyro", None), "gy": ("gyro", None), "gz": ("gyro", None),
    "encoder_counts": ("encoder", "counts"), "enc_counts": ("encoder", "counts"), "counts": ("encoder", "counts"),
}
_SUFFIXES = {
    "s": "s", "sec": "s", "ms": "ms", "us": "us", "µs": "us", "ns": "ns",
    "deg": "deg", "rad": "rad",
    "dps": "deg/s", "degs": "deg/s", "deg_s": "deg/s", "degps": "deg/s", "deg/s": "deg/s",
    "rads": "rad/s", "rad_s": "rad/s", "radps": "rad/s", "rad/s": "rad/s",
    "°": "deg", "°/s": "deg/s",
}


@dataclass(frozen=True)
class ChannelSpec:
    """Where channels come from and in which unit they were recorded.

    Parameters
    ----------
    maps : dict of str to str
        CHANNEL -> SOURCE (a CSV column name, or an MCAP ``TOPIC.FIELD.PATH``).
    units : dict of str to str
        CHANNEL -> unit as written by the user, e.g. ``"rad/s"`` or ``"-deg"``.
    decimal : {None, ".", ","}
        CSV decimal mark (``--decimal``); None detects it.
    skip_rows : int or None
        CSV lines at the top that are not the table (``--skip-rows``); None: found from the text.
    """

    maps: dict[str, str] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    decimal: str | None = None
    skip_rows: int | None = None


def _split_item(item: str, option: str) -> tuple[str, str]:
    if "=" not in item:
        raise UnitError(f"{option} {item!r}: expected CHANNEL=VALUE, e.g. {option} gyro=...")
    channel, value = (s.strip() for s in item.split("=", 1))
    channel = channel.lower()
    if channel not in SPEC_CHANNELS:
        raise UnitError(
            f"{option} {item!r}: unknown channel {channel!r}; channels are {', '.join(SPEC_CHANNELS)}"
        )
    if not value:
        raise UnitError(f"{option} {item!r}: empty value after '='")
    return channel, value


def parse_unit(text: str, channel: str | None = None) -> tuple[str, float]:
    """Parse a unit, optionally with a leading ``-``, and check it fits the channel.

    Parameters
    ----------
    text : str
        E.g. ``"rad/s"``, ``"-deg"``, ``"ms"``.
    channel : str, optional
        One of :data:`SPEC_CHANNELS`; when given, the unit's kind must match it.

    Returns
    -------
    canonical : str
        The canonical unit with its sign, e.g. ``"-rad/s"``.
    factor : float
        Multiply recorded values by this to get internal units (s, deg, deg/s).
    """
    raw = text.strip()
    sign = -1.0 if raw.startswith("-") else 1.0
    base = (raw[1:] if raw[:1] in ("+", "-") else raw).strip().lower()   # one sign at most: "--deg/s" is no unit
    base = _ALIASES.get(base, base)
    counts = _COUNT_RE.match(base)
    if counts is not None:
        value = float(counts.group(2))
        if not (math.isfinite(value) and value > 0):
            raise UnitError(f"unit {text!r}: the sensitivity after ':' must be a positive number")
        kind, to_factor = _COUNTS[counts.group(1)]
        base, factor = f"{counts.group(1)}:{value:g}", to_factor(value)
    elif base not in _UNITS:
        raise UnitError(f"unknown unit {text!r}; units are {', '.join(_UNITS)}, lsb:S (S LSB per deg/s) and "
                        f"counts:N (N per turn) (leading '-' flips the sign)")
    else:
        kind, factor = _UNITS[base]
    if channel is not None and _KIND[channel] != kind:
        allowed = [u for u, (k, _) in _UNITS.items() if k == _KIND[channel]]
        allowed += [f"{c}:{'S' if c == 'lsb' else 'N'}" for c, (k, _) in _COUNTS.items() if k == _KIND[channel]]
        raise UnitError(f"unit {text!r} does not fit channel {channel!r}; use one of {', '.join(allowed)}")
    if kind == "time" and sign < 0:
        raise UnitError(f"unit {text!r}: time cannot have its sign flipped")
    return ("-" if sign < 0 else "") + base, sign * factor


def unit_kind(unit: str) -> str:
    """``"angle"``, ``"rate"`` or ``"time"``: what a (canonical) unit measures."""
    base = unit.lstrip("+-")
    m = _COUNT_RE.match(base)
    return _COUNTS[m.group(1)][0] if m is not None else _UNITS[base][0]


def unit_factor(unit: str) -> float:
    """Factor from ``unit`` (e.g. ``"-rad/s"``) to the internal unit of its kind."""
    return parse_unit(unit)[1]


def to_internal(values: np.ndarray, unit: str, copy: bool = True) -> np.ndarray:
    """Convert ``values`` recorded in ``unit`` to internal units (float64).

    Degrees are returned unscaled (exactly), radians via ``np.rad2deg`` so that a
    ``deg -> rad -> deg`` round trip is exact to an ulp. With ``copy=False`` the
    input itself may be returned when no conversion is needed.
    """
    canonical, factor = parse_unit(unit)
    base = canonical.lstrip("-")
    out = np.asarray(values, dtype=np.float64)
    if base in ("rad", "rad/s"):
        out = np.rad2deg(out)
    elif factor not in (1.0, -1.0):
        out = out * abs(factor)
    elif copy:
        out = out.copy()
    if canonical.startswith("-"):
        out = -out
    return out


def _suffix_re() -> re.Pattern:
    alts = "|".join(re.escape(s) for s in sorted(_SUFFIXES, key=len, reverse=True))
    return re.compile(r"(?:^|[_\-\s\[(/.])(" + alts + r")[\])]?$")


_SUFFIX_RE = _suffix_re()


def unit_from_name(name: str, channel: str) -> str | None:
    """The unit a name's suffix states (``gyro_dps`` -> ``deg/s``), or None when it states none.

    Only suffixes that fit the channel's kind count (``tilt_s`` states no angle unit).
    """
    m = _SUFFIX_RE.search(name.strip().lower())
    if m is None:
        return None
    unit = _SUFFIXES[m.group(1)]
    return unit if _UNITS[unit][0] == _KIND[channel] else None


def match_channel(name: str) -> tuple[str, str | None] | None:
    """Which channel a column name denotes, and the unit its suffix states.

    Returns ``(channel, unit or None)``, or None when the name is no channel name.
    ``"time_ms"`` -> ``("time", "ms")``, ``"Gyro"`` -> ``("gyro", None)``,
    ``"gyro_rad_s"`` -> ``("gyro", "rad/s")``, ``"gyro [deg/s]"`` -> ``("gyro", "deg/s")``,
    ``"millis"`` -> ``("time", "ms")``, ``"gx"`` -> ``("gyro", None)``, ``"encoder_counts"`` ->
    ``("encoder", "counts")`` (counts, how many per turn not said).
    """
    low = name.strip().lower()
    if low in _WHOLE_NAMES:
        return _WHOLE_NAMES[low]
    channel = _BASE_CHANNEL.get(low)
    if channel is not None:
        return channel, None
    m = _SUFFIX_RE.search(low)  # once per name: a header of 200,000 columns is read in linear time
    if m is None:
        return None
    channel = _BASE_CHANNEL.get(low[: m.start(1)].rstrip(" _-[("))
    if channel is None:
        return None
    unit = _SUFFIXES[m.group(1)]
    return (channel, unit) if _UNITS[unit][0] == _KIND[channel] else None


def column_listing(names: Sequence[str], limit: int = 20) -> str:
    """Column names for a message: all of them, or the first ``limit`` and how many there are."""
    shown = ", ".join(repr(n) for n in names[:limit])
    return shown if len(names) <= limit else f"{shown}, ... ({len(names)} columns)"


def discover_columns(names: Sequence[str], spec: ChannelSpec,
                     stated: Mapping[str, str] | None = None) -> dict[str, tuple[str, str]]:
    """Find each channel's column and unit from the column names and the spec.

    Parameters
    ----------
    names : sequence of str
        Column names as in the file.
    spec : ChannelSpec
        Explicit ``--map`` / ``--unit`` choices; they win over discovery.
    stated : mapping of str to str, optional
        Column name -> unit stated by the file's unit row (canonical, see :func:`parse_unit`).
        ``--unit`` wins over it; a name suffix that says otherwise is an error.

    Returns
    -------
    dict
        CHANNEL -> (column name, unit). The time unit is ``""`` when neither the
        name nor ``--unit time=`` states it (the reader infers it from the data).

    Raises
    ------
    ChannelNotFound
        A mapped column does not exist, or two columns look like the same channel.
    """
    found: dict[str, tuple[str, str]] = {}
    candidates: dict[str, list[tuple[str, str | None]]] = {}
    for name in names:
        m = match_channel(name)
        if m is not None:
            candidates.setdefault(m[0], []).append((name, m[1]))
    listing = column_listing(names)
    for channel in SPEC_CHANNELS:
        if channel in spec.maps:
            src = spec.maps[channel]
            exact = [n for n in names if n == src] or [n for n in names if n.strip().lower() == src.strip().lower()]
            if not exact:
                raise ChannelNotFound(f"--map {channel}={src}: no such column; columns are {listing}")
            col, unit = exact[0], None
            hit = match_channel(col)
            if hit is not None and hit[0] == channel and hit[1] != "counts":
                unit = hit[1]
            if unit is None and channel != "time":
                unit = unit_from_name(col, channel)
        else:
            cands = candidates.get(channel, [])
            if not cands:
                continue
            if len(cands) > 1:
                names_c = ", ".join(repr(c[0]) for c in cands)
                raise ChannelNotFound(
                    f"ambiguous {channel} channel: columns {names_c} all look like it; "
                    f"choose one with --map {channel}=COLUMN"
                )
            col, unit = cands[0]
        if channel in spec.units:
            unit = parse_unit(spec.units[channel], channel)[0]
        elif unit == "counts":
            raise UnitError(f"column {col!r} holds encoder counts: say how many make a turn with "
                            f"--unit encoder=counts:N (e.g. --unit encoder=counts:4096)")
        elif stated and col in stated:
            row = stated[col]
            if unit_kind(row) != _KIND[channel]:
                raise UnitError(f"the unit row says {row!r} for column {col!r}, which is the {channel} channel; "
                                f"say its unit with --unit {channel}=UNIT")
            if unit is not None and unit != row:
                raise UnitError(f"column {col!r}: its name says {unit!r} but the unit row says {row!r}; "
                                f"say which with --unit {channel}=UNIT")
            unit = row
        found[channel] = (col, unit or _DEFAULT_UNIT.get(channel, ""))
    used = [c for c, _ in found.values()]
    dup = {c for c in used if used.count(c) > 1}
    if dup:
        raise ChannelNotFound(f"column {sorted(dup)[0]!r} is mapped to more than one channel")
    return found


def parse_spec(map_items: Sequence[str] = (), unit_items: Sequence[str] = (),
               decimal: str | None = None, skip_rows: int | None = None) -> ChannelSpec:
    """Parse repeatable ``--map CHANNEL=SOURCE`` and ``--unit CHANNEL=UNIT`` options.

    Parameters
    ----------
    map_items : sequence of str
        E.g. ``["gyro=/imu/data.angular_velocity.y", "time=stamp_us"]``.
    unit_items : sequence of str
        E.g. ``["gyro=-rad/s", "time=ms"]``.
    decimal : {None, ".", ","}
        ``--decimal``: the CSV decimal mark (None: detected).
    skip_rows : int or None
        ``--skip-rows``: CSV lines at the top that are not the table (None: found from the text).

    Returns
    -------
    ChannelSpec

    Raises
    ------
    UnitError
        Malformed item, unknown channel or unit, a unit that does not fit its
        channel, or the same channel given twice.
    """
    maps: dict[str, str] = {}
    units: dict[str, str] = {}
    for option, items, target in (("--map", map_items, maps), ("--unit", unit_items, units)):
        for item in items:
            channel, value = _split_item(item, option)
            if channel in target:
                raise UnitError(f"{option} {channel}= given twice ({target[channel]!r} and {value!r})")
            if option == "--unit":
                try:
                    value = parse_unit(value, channel)[0]
                except UnitError as exc:  # name the option the user typed
                    raise UnitError(f"--unit {channel}={value}: {exc}") from None
            target[channel] = value
    if decimal is not None and decimal not in (".", ","):
        raise UnitError(f"--decimal {decimal!r}: the decimal mark is '.' or ','")
    if skip_rows is not None and (isinstance(skip_rows, bool) or not isinstance(skip_rows, int) or skip_rows < 0):
        raise UnitError(f"--skip-rows {skip_rows!r}: a number of lines, >= 0")
    return ChannelSpec(maps=maps, units=units, decimal=decimal, skip_rows=skip_rows)
