"""CSV reader: one column per channel, each channel on its own timestamps.

Format accepted
---------------
* Optional ``#`` comment lines (anywhere), blank lines ignored.
* One header line, then data rows. Delimiter sniffed from the header: ``,``, ``;`` or tab. Lines
  before the header that are not the table (a serial monitor's boot text) are skipped with a warning
  naming how many (``--skip-rows N`` says how many instead).
* A time column (``t``, ``time``, ``timestamp``, optionally with a unit suffix:
  ``time_s``, ``time_ms``, ``t_us``, ``timestamp_ns``) and channel columns
  (see :mod:`tiltlog.io.spec`).
* Sparse multi-rate files: a channel's samples are the rows where its cell is
  non-empty, so a 1 kHz encoder, a 500 Hz gyro and a 75 Hz tilt sensor can share
  one file with empty cells.
* Time unit: from ``--unit time=``, else the name suffix, else inferred from the
  median time step (:func:`infer_time_unit`, with a warning).
* A 32-bit microsecond counter that wraps (2**32 us, ~71.6 min) is unwrapped, with a warning.
* Empty cells mean "no sample at this time"; cells saying ``nan`` / ``inf`` are
  dropped with a warning (a NaN block).
* A truncated last line (fewer fields than the header, as left by a crash) is
  dropped with a warning naming the line; pandas' C engine would silently fill it with NaN.
"""

from __future__ import annotations

import csv as _csv
import math
import mmap
from fractions import Fraction
import os
import re
from typing import Callable

import numpy as np
import pandas as pd

from tiltlog.errors import ChannelNotFound, LogFormatError
from tiltlog.io.clean import monotonic_keep
from tiltlog.io.csv_sniff import CsvLayout, sniff_layout, unit_token
from tiltlog.io.spec import ChannelSpec, column_listing, discover_columns, to_internal
from tiltlog.io.timecol import relative_seconds, ticks_from_float, ticks_from_text
from tiltlog.log import RawChannel, TimeSource

__all__ = ["read_csv_channels", "infer_time_unit", "US_WRAP", "MAX_CLOCK_S"]

#: Period of a wrapping 32-bit microsecond counter, in microseconds.
US_WRAP = 2**32
_HEAD_BYTES = 1 << 16
_TIME_DIVISOR = {"s": 1, "ms": 1_000, "us": 1_000_000, "ns": 1_000_000_000}


def _is_data(line: str) -> bool:
    s = line.strip()
    return bool(s) and not s.startswith("#")


def infer_time_unit(t: np.ndarray) -> tuple[str, float]:
    """Guess the unit of a time column from its median step.

    The unit chosen is the one of s, ms, us, ns that makes the sample rate
    closest (in decades) to 200 Hz -- rigs like ours log between ~10 Hz and ~10 kHz.
    E.g. a median step of 0.002 -> s (500 Hz), 1 -> ms (1 kHz), 2000 -> us,
    2e6 -> ns.

    Returns
    -------
    unit : str
    median_step : float
        In the column's own unit.
    """
    d = np.diff(t[: 200_001].astype(np.float64))
    d = d[d > 0]
    if d.size == 0:
        return "s", float("nan")
    step = float(np.median(d))
    best = min(_TIME_DIVISOR, key=lambda u: abs(math.log10(_TIME_DIVISOR[u] / step) - math.log10(200.0)))
    return best, step


class _Lines:
    """Maps a data-row index to its 1-based line number in the file (built lazily, on error paths)."""

    def __init__(self, path, header_line: int, skip: int | None = None, encoding: str = "utf-8"):
        self.path, self.header_line, self._map, self.skip, self.encoding = path, header_line, None, skip, encoding

    def __call__(self, row: int) -> str:
        if self._map is None:
            nums = []
            with open(self.path, encoding=self.encoding, errors="replace") as f:
                for num, line in enumerate(f, start=1):
                    if num > self.header_line and num != self.skip and _is_data(line):
                        nums.append(num)
            self._map = np.asarray(nums, dtype=np.int64)
        return f"line {int(self._map[row])}" if 0 <= row < self._map.shape[0] else f"data row {row + 1}"


def _last_line(path) -> tuple[str, bool]:
    """The last data line of the file and whether the file ends with a newline.

    Read from a tail of 64 KiB, or as long as holds that line whole (tails growing fourfold).
    """
    size = os.path.getsize(path)
    want = _HEAD_BYTES
    with open(path, "rb") as f:
        while True:
            f.seek(max(0, size - want))
            tail = f.read()
            lines = tail.decode("utf-8", errors="replace").splitlines()
            whole = lines if want >= size else lines[1:]  # the tail's first line may be cut
            last = next((line for line in reversed(whole) if _is_data(line)), None)
            if last is not None or want >= size:
                return last or "", tail.endswith((b"\n", b"\r"))
            want *= 4


def _scan(path, needle: bytes, start: int = 0) -> bool:
    """True when ``needle`` occurs in the file at or after byte ``start`` (memchr-fast, via mmap)."""
    with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
        return mm.find(needle, start) != -1


def _has_nan_tokens(path, start: int) -> bool:
    with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
        return _NAN_RE.search(mm, start) is not None


def _read_frame(path, lay: CsvLayout, width: int | None = None, **extra) -> pd.DataFrame:
    """Parse with the C engine, adding only the options this file needs (each costs parse time).

    With ``width``, the header line is skipped and the columns are numbered ``0 .. width - 1``:
    the parser pads a short row to the number of names it has, so a header far wider than the
    rows (200,000 names over rows of 3 fields) would cost rows x header fields otherwise.
    """
    skip = lay.skip_lines
    if width is None:
        opts = dict(sep=lay.delimiter, header=0, engine="c", skiprows=skip if lay.unit_line else len(skip))
    else:
        opts = dict(sep=lay.delimiter, header=None, names=range(width), engine="c",
                    skiprows=sorted(skip + [lay.header_line - 1]) if lay.unit_line else lay.header_line)
    if lay.encoding != "utf-8":
        opts["encoding"] = lay.encoding
    if lay.decimal != ".":
        opts["decimal"] = lay.decimal
    if _scan(path, b"#", lay.header_end):
        opts["comment"] = "#"
    if lay.spaced:
        opts["skipinitialspace"] = True
    opts.update(extra)
    try:
        return pd.read_csv(path, **opts)
    except pd.errors.EmptyDataError:
        raise LogFormatError(f"{path}: empty file (no header line)") from None
    except UnicodeDecodeError as exc:
        raise LogFormatError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start} of a block)") from None
    except (pd.errors.ParserError, ValueError) as exc:
        raise LogFormatError(f"{path}: malformed CSV: {exc}".replace("\n", " ").strip()) from None


def _width(lay: CsvLayout, used: list[int]) -> int:
    """How many fields a row is padded to: the header's, unless the rows are narrower (then theirs, or the channels').

    The parser needs at least as many names as the first data row has fields.
    """
    if lay.row_fields == 0:
        return len(lay.names)
    return min(len(lay.names), max(max(used) + 1, lay.row_fields))


_NAN_TOKENS = ("nan", "-nan", "+nan", "na", "n/a", "null", "none", "inf", "-inf", "+inf")
_NAN_RE = re.compile(rb"[nN][aA]|[iI][nN][fF]|null|NULL|None")


def _numeric(path, frame: pd.DataFrame, col: int, where: Callable[[int], str],
             last_soft: bool) -> tuple[np.ndarray, np.ndarray | None, bool]:
    """Column as float64; raise on text, naming the line and column.

    Empty cells become NaN silently (no sample at this time, as in a sparse
    multi-rate file); cells that *say* NaN / inf are a sensor or logger failure and
    are reported. Returns ``(values, explicit_nan_mask or None, drop_last_row)``.
    """
    s = frame.iloc[:, col]
    name = str(frame.columns[col])
    if s.dtype == np.float64:
        v = s.to_numpy()
        inf = np.isinf(v)
        return v, (inf if inf.any() else None), False
    if pd.api.types.is_numeric_dtype(s.dtype) and not pd.api.types.is_bool_dtype(s.dtype):
        v = s.to_numpy(dtype=np.float64, na_value=np.nan)
        inf = np.isinf(v)
        return v, (inf if inf.any() else None), False
    tok = s.astype("str").str.strip().str.lower().isin(_NAN_TOKENS).to_numpy() & s.notna().to_numpy()
    num = pd.to_numeric(s.where(~tok), errors="coerce")
    v = num.to_numpy(dtype=np.float64, na_value=np.nan)
    bad = np.flatnonzero(np.isnan(v) & s.notna().to_numpy() & ~tok)
    explicit = tok | np.isinf(v)
    if bad.size == 0:
        return v, explicit, False
    if last_soft and bad.size == 1 and int(bad[0]) == len(s) - 1:
        return v, explicit, True
    i = int(bad[0])
    cell = str(s.iloc[i])
    shown = repr(cell) if len(cell) <= 40 else f"{cell[:32]!r}... ({len(cell)} characters)"
    raise LogFormatError(
        f"{path}: {where(i)}, column {name!r}: {shown} is not a number"
        + (f" ({bad.size} such cells in this column)" if bad.size > 1 else "")
    )


#: The largest time a clock can read, in seconds: int64 nanoseconds (about 292 years either side of 1970).
MAX_CLOCK_S = 2.0**63 / 1e9


def _off_clock(t: np.ndarray, unit: str) -> np.ndarray | None:
    """Which times are no clock reading in ``unit`` (inf, or beyond :data:`MAX_CLOCK_S`); None when all are."""
    if t.dtype.kind != "f" and t.dtype.kind not in "iu":
        return None
    limit = MAX_CLOCK_S * _TIME_DIVISOR[unit]
    with np.errstate(invalid="ignore"):
        off = ~(np.abs(t.astype(np.float64, copy=False)) < limit)
    return off if off.any() else None


def _cell_text(v) -> str:
    return f"{float(v):g}"


def _time_ticks(path, lay: CsvLayout, width: int, col: int, traw: np.ndarray, n: int,
                rows: np.ndarray | None) -> tuple[np.ndarray, int, bool, str]:
    """The time column as exact integer ticks, ticks per column unit, whether exact, and a note.

    See :mod:`tiltlog.io.timecol`. Not exact (the float values, a note): exponent notation.
    """
    if traw.dtype.kind in "iu":
        return traw.astype(np.int64, copy=False), 1, True, ""
    if traw.size == 0:
        return traw, 1, True, ""
    got = ticks_from_float(traw)
    if got is None:
        cells = _read_frame(path, lay, width, usecols=[col], dtype=str, keep_default_na=False).iloc[:n, 0]
        cells = cells if rows is None else cells.iloc[rows]
        got = ticks_from_text(cells, lay.decimal)
    if got is None:
        return traw, 1, False, ("not plain decimal numbers (exponent notation?); its times are only as exact "
                                "as float64 at their size")
    return got[0], got[1], True, ""


def read_csv_channels(path: str | os.PathLike, spec: ChannelSpec | None = None
                      ) -> tuple[dict[str, RawChannel], TimeSource, list[str]]:
    """Read a CSV log into one :class:`RawChannel` per channel found.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file (never modified).
    spec : ChannelSpec, optional
        ``--map`` / ``--unit`` choices; defaults find the columns by name.

    Returns
    -------
    channels : dict of str to RawChannel
        Values in internal units (deg, deg/s), times in seconds.
    time_source : TimeSource
        Kind ``"column"``, e.g. ``str()`` ``"column 'time_ms' (ms)"``.
    warnings : list of str

    Raises
    ------
    LogFormatError
        Empty file, header only, binary data, text in a numeric column (line and
        column named), time going backwards.
    ChannelNotFound
        No time column, or a mapped column missing (the message lists the columns).
    """
    spec = spec or ChannelSpec()
    lay = sniff_layout(path, spec.decimal, spec.skip_rows)
    delim, names, header_line, header_end = lay.delimiter, lay.names, lay.header_line, lay.header_end
    stated = {c: u for c, u in ((c, unit_token(t)) for c, t in lay.units.items()) if u is not None}
    found = discover_columns(names, spec, stated)
    listing = column_listing(names)
    if "time" not in found:
        raise ChannelNotFound(f"{path}: no time column (t, time, time_s, time_ms, t_us, ...); columns are {listing}; "
                              "name it with --map time=COLUMN")
    missing = [c for c in ("tilt", "gyro") if c not in found]
    if missing:
        raise ChannelNotFound(f"{path}: no {' or '.join(missing)} column; columns are {listing}; "
                              f"name it with --map {missing[0]}=COLUMN")
    index = {}
    for i, name in enumerate(names):
        index.setdefault(name, i)
    used = sorted({index[col] for col, _ in found.values()})
    pos_file = {col: index[col] for col, _ in found.values()}
    if lay.row_fields > len(names):
        raise LogFormatError(f"{path}: the header (line {header_line}) has {len(names)} fields but the first "
                             f"data row has {lay.row_fields}")
    width = _width(lay, used)
    # only the channels' columns become arrays (a wide file's others are tokenised, never converted)
    frame = _read_frame(path, lay, width, usecols=used)
    warnings: list[str] = []
    where = _Lines(path, header_line, lay.unit_line, "utf-8" if lay.encoding == "utf-8-sig" else lay.encoding)
    if lay.skipped and spec.skip_rows is None:
        warnings.append(f"{path}: {lay.skipped} line(s) before the header skipped (not CSV: boot text of the "
                        f"logger?); the table starts at line {header_line} (--skip-rows N to say where)")
    if lay.encoding == "cp1252":
        warnings.append(f"{path}: not UTF-8; read as Windows-1252 text (as Excel saves a plain CSV)")
    if len(frame) == 0:
        raise LogFormatError(f"{path}: header only, no data rows (line {header_line} is the header)")
    frame.columns = [names[i] for i in used]
    pos = {col: used.index(index[col]) for col, _ in found.values()}  # file column -> frame column
    last, ends_nl = _last_line(path)
    try:
        nfields = len(next(_csv.reader([last], delimiter=delim))) if last else len(names)
    except _csv.Error as exc:
        raise LogFormatError(f"{path}: its last line is not a log line ({exc})") from None
    drop_last = nfields < len(names)
    if drop_last:
        warnings.append(f"{path}: truncated last line dropped ({where(len(frame) - 1)} has {nfields} of "
                        f"{len(names)} fields)")
        frame = frame.iloc[:-1]
    arrays: dict[str, np.ndarray] = {}
    explicit_nan: dict[str, np.ndarray] = {}
    soft_dropped = False
    for col, i in pos.items():
        values, nan_mask, soft = _numeric(path, frame, i, where, last_soft=not ends_nl and not drop_last)
        if soft and not soft_dropped:
            soft_dropped = True
            warnings.append(f"{path}: truncated last line dropped ({where(len(frame) - 1)}: {col!r} is cut off)")
        arrays[col] = values
        if nan_mask is not None:
            explicit_nan[col] = nan_mask
    has_nan = [c for c, v in arrays.items() if c not in explicit_nan and np.isnan(v).any()]
    if has_nan and _has_nan_tokens(path, header_end):
        # slow path, only for files that spell NaN out: empty cells (no sample) vs "nan" (a failed sample)
        text = _read_frame(path, lay, width, usecols=[pos_file[c] for c in has_nan],
                           dtype=str, keep_default_na=False, na_values=[""])
        for c in has_nan:
            tok = text[pos_file[c]].str.strip().str.lower().isin(_NAN_TOKENS).to_numpy()
            explicit_nan[c] = tok[: len(frame)]
    n = len(frame) - (1 if soft_dropped else 0)
    if n == 0:
        raise LogFormatError(f"{path}: no complete data rows")
    tcol, tunit = found["time"]
    traw = frame.iloc[:, pos[tcol]].to_numpy()[:n]
    if traw.dtype.kind not in "iu":
        traw = arrays[tcol][:n]
    rows: np.ndarray | None = None  # data-row indices kept; None = all (no copies in the common case)
    if traw.dtype.kind == "f" and np.isnan(traw).any():
        ok_t = ~np.isnan(traw)
        warnings.append(f"{path}: {int((~ok_t).sum())} row(s) without a time value dropped "
                        f"(first at {where(int(np.flatnonzero(~ok_t)[0]))})")
        rows = np.flatnonzero(ok_t)
        traw = traw[rows]

    def row(i: int) -> int:
        return int(i if rows is None else rows[i])

    inferred = None
    if not tunit:  # from the values as parsed (the median step does not need exact digits)
        finite = traw[:200_001]
        finite = finite[np.abs(finite) < MAX_CLOCK_S * _TIME_DIVISOR["ns"]] if finite.dtype.kind == "f" else finite
        tunit, step = infer_time_unit(finite)
        inferred = float(step)
        if tunit != "s":
            warnings.append(f"{path}: time column {tcol!r} taken to be in {tunit} (median step {step:g}); "
                            "override with --unit time=UNIT")
    off = _off_clock(traw, tunit)
    if off is not None:
        bad = np.flatnonzero(off)
        first = f"{where(row(int(bad[0])))}: {_cell_text(traw[bad[0]])}"
        if 2 * bad.size > traw.shape[0]:
            raise LogFormatError(
                f"{path}: column {tcol!r}: {bad.size} of {traw.shape[0]} times are not a clock in {tunit} "
                f"(beyond +-{MAX_CLOCK_S:.3g} s, about 292 years, or inf; first at {first}); "
                + ("name the column's unit with --unit time=UNIT (ms, us, ns)" if tunit != "ns" else
                   "not a time column? name it with --map time=COLUMN"))
        warnings.append(f"{path}: column {tcol!r}: {bad.size} row(s) whose time is not a clock reading dropped "
                        f"(inf or beyond +-{MAX_CLOCK_S:.3g} s; first at {first})")
        keep_t = np.flatnonzero(~off)
        rows = keep_t if rows is None else rows[keep_t]
        traw = traw[keep_t]

    traw, per_unit, exact, msg = _time_ticks(path, lay, width, pos_file[tcol], traw, n, rows)
    if msg:
        warnings.append(f"{path}: column {tcol!r}: {msg}")
    if tunit == "us" and traw.size > 1:
        wraps = np.diff(traw) < -(US_WRAP * per_unit // 2)
        if wraps.any() and exact:
            traw = traw.astype(np.int64) + US_WRAP * per_unit * np.concatenate(([0], np.cumsum(wraps)))
            warnings.append(f"{path}: 32-bit microsecond counter in {tcol!r} wrapped {int(wraps.sum())} time(s) "
                            f"(first at {where(row(np.flatnonzero(wraps)[0] + 1))}); unwrapped")
    keep, msgs = monotonic_keep(traw, lambda i: where(row(i)), f"column {tcol!r}", per_unit)
    warnings += [f"{path}: {m}" for m in msgs]
    if keep is not None:
        rows = np.flatnonzero(keep) if rows is None else rows[keep]
        traw = traw[keep]
    if exact:
        t_s = relative_seconds(traw, per_unit * _TIME_DIVISOR[tunit])
    else:  # not exact decimals: the first value is still subtracted before anything else
        t_s = (traw - traw[0]) / _TIME_DIVISOR[tunit] if traw.size else traw
    # the origin in integer ns, for outputs on the source's clock (RawChannel.t0_ns); t_s counts from it
    if exact:
        tps = per_unit * _TIME_DIVISOR[tunit]
        t0_ns = int(round(Fraction(int(traw[0]) * 1_000_000_000, tps))) if traw.size else 0
    else:
        t0_ns = int(round(float(traw[0]) * 1e9 / _TIME_DIVISOR[tunit])) if traw.size else 0
    channels: dict[str, RawChannel] = {}
    for channel, (col, unit) in found.items():
        if channel == "time":
            continue
        v = arrays[col][:n] if rows is None else arrays[col][rows]
        if col in explicit_nan:
            flagged = explicit_nan[col][:n] if rows is None else explicit_nan[col][rows]
            if flagged.any():
                bad = np.flatnonzero(flagged)
                warnings.append(f"{path}: column {col!r}: {bad.size} NaN / inf value(s) dropped, first at "
                                f"{where(row(bad[0]))}")
        ok = np.isfinite(v)
        t_c = t_s
        if not ok.all():
            t_c, v = t_s[ok], v[ok]
        channels[channel] = RawChannel(channel, t_c, to_internal(v, unit, copy=False), f"column {col!r}", unit,
                                       t0_ns=t0_ns)
    time_source = TimeSource("column", tcol, tunit, inferred)
    return channels, time_source, warnings
