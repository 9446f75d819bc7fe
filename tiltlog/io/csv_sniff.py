"""How a CSV file is laid out, read from its first 64 KiB: encoding, delimiter, decimal mark, header, unit row.

What real files bring, and what is done with it:

* a UTF-8 byte-order mark (Excel's "CSV UTF-8") is skipped; a file that is not UTF-8 but
  decodes as Windows-1252 (Excel's plain "CSV" with a ``°`` in a header) is read as such;
  UTF-16 (Excel's "Unicode text") is refused with the fix;
* line ends ``\\n``, ``\\r\\n`` or ``\\r``; an Excel ``sep=;`` first line names the delimiter;
* the delimiter (``,``, ``;`` or tab) is sniffed from the header and the first data line;
* decimal commas (``0,25``) are detected when the delimiter is ``;`` or tab, or forced with
  ``decimal=","`` (``--decimal ,``);
* a **unit row** right under the header (``s,deg,deg/s,deg``, ``[s];[°];[°/s]``: no cell a
  number, at least one a unit) is skipped and its units used (:attr:`CsvLayout.units`).
"""

from __future__ import annotations

import csv as _csv
import os
import re
from dataclasses import dataclass, field

from tiltlog.errors import LogFormatError, UnitError

__all__ = ["CsvLayout", "sniff_layout", "unit_token"]

_HEAD_BYTES = 1 << 16
_SAMPLE_CELLS = 256  # cells per line looked at for the decimal mark (a wide file's lines stay cheap)
_BOM = b"\xef\xbb\xbf"
_LINE_END = re.compile(r"\r\n|\r|\n")
_NUMBER = re.compile(r"^[+-]?(\d+([.,]\d*)?|[.,]\d+)([eE][+-]?\d+)?$")
_COMMA_DECIMAL = re.compile(r"^[+-]?\d*,\d+$")
_DOT_DECIMAL = re.compile(r"^[+-]?\d*\.\d+([eE][+-]?\d+)?$")
_UNIT_ALIASES = {"°": "deg", "°/s": "deg/s", "deg/sec": "deg/s", "rad/sec": "rad/s", "degrees": "deg",
                 "radians": "rad", "sec": "s", "seconds": "s", "µs": "us", "μs": "us"}


@dataclass(frozen=True)
class CsvLayout:
    """The layout of a CSV log.

    Attributes
    ----------
    delimiter, decimal, encoding : str
        What ``pandas.read_csv`` needs (``encoding`` is ``"utf-8-sig"``, ``"utf-8"`` or ``"cp1252"``).
    names : list of str
        Column names (stripped, no byte-order mark).
    header_line : int
        1-based line number of the header.
    header_end : int
        Byte offset just past the header line (or the unit row when there is one).
    spaced : bool
        Cells start with spaces after the delimiter.
    unit_line : int or None
        1-based line number of the unit row.
    units : dict of str to str
        Column name -> the unit token its unit-row cell states (raw, as written).
    row_fields : int
        Fields in the first data row (0: none in the first block).
    skipped : int
        Lines before the header that were skipped as not part of the table (a serial monitor's boot text,
        or ``--skip-rows``), comments and blank lines not counted.
    """

    delimiter: str
    names: list[str]
    header_line: int
    header_end: int
    spaced: bool
    decimal: str = "."
    encoding: str = "utf-8"
    unit_line: int | None = None
    units: dict[str, str] = field(default_factory=dict)
    row_fields: int = 0
    skipped: int = 0

    @property
    def skip_lines(self) -> list[int]:
        """0-based physical lines pandas must skip (everything above the header, and the unit row)."""
        return list(range(self.header_line - 1)) + ([self.unit_line - 1] if self.unit_line else [])


def _is_data(line: str) -> bool:
    s = line.strip()
    return bool(s) and not s.startswith("#")


def unit_token(text: str) -> str | None:
    """The unit a unit-row cell names (``"[deg/s]"`` -> ``"deg/s"``), or None when it names none."""
    from tiltlog.io.spec import parse_unit

    tok = text.strip().strip("[]()").strip()
    tok = _UNIT_ALIASES.get(tok.lower(), tok)
    if not tok:
        return None
    try:
        return parse_unit(tok)[0]
    except UnitError:
        return None


def _decode(path, head: bytes) -> tuple[str, str]:
    if head.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise LogFormatError(f"{path}: UTF-16 text (as Excel's 'Unicode Text' saves it); save it as "
                             "'CSV UTF-8' or convert it, e.g. iconv -f UTF-16 -t UTF-8")
    if b"\x00" in head:
        raise LogFormatError(f"{path}: binary data, not a CSV / text log (and not an MCAP: no MCAP magic)")
    if head.startswith(_BOM):
        head, enc = head[len(_BOM):], "utf-8-sig"
    else:
        enc = "utf-8"
    try:
        return head.decode("utf-8"), enc
    except UnicodeDecodeError as exc:
        if exc.start >= len(head) - 4:  # a multi-byte character cut at the end of the block
            return head[: exc.start].decode("utf-8"), enc
        try:
            return head.decode("cp1252"), "cp1252"
        except UnicodeDecodeError:
            raise LogFormatError(f"{path}: not a text log (invalid UTF-8 at byte {exc.start})") from None


def _head_lines(path) -> tuple[str, str, list[int], list[str]]:
    """The file's first block as text, its encoding, the line ends' offsets and the lines.

    The block is 64 KiB, or as many bytes as hold the header line and the two lines after it whole
    (a header of 200,000 columns is megabytes long), read in blocks growing fourfold: linear
    in the header's width.
    """
    size = os.path.getsize(path)
    want = _HEAD_BYTES
    with open(path, "rb") as f:
        while True:
            f.seek(0)
            head = f.read(want)
            if not head.strip():
                raise LogFormatError(f"{path}: empty file")
            text, enc = _decode(path, head)
            ends = [m.end() for m in _LINE_END.finditer(text)]
            starts = [0] + ends
            lines = [text[a:b].rstrip("\r\n") for a, b in zip(starts, ends + [len(text)])]
            whole = sum(1 for line in lines[: len(ends)] if _is_data(line))
            if len(head) >= size or whole >= 4:  # (a sep= line,) the header, (a unit row,) a data row whole
                return text, enc, ends, lines
            want *= 4


def _row_fields(path, line: str, delimiter: str, **kw) -> list[str]:
    """One line's fields (the csv module's quoting rules); a field beyond its limit (128 KiB) is no log's."""
    try:
        return next(_csv.reader([line], delimiter=delimiter, **kw))
    except _csv.Error as exc:
        raise LogFormatError(f"{path}: not a log line ({exc}) in its first lines") from None


def _fields(line: str) -> int:
    return max(line.count(d) for d in (",", ";", "\t"))


def _numeric_row(line: str) -> bool:
    cells = [c.strip() for c in re.split(r"[,;\t]", line) if c.strip()]
    return len(cells) >= 2 and sum(bool(_NUMBER.match(c)) for c in cells) >= 0.5 * len(cells)


def _table_start(lines: list[str], data_idx: list[int]) -> int:
    """Position in ``data_idx`` of the header: the first line with a delimiter that the next data lines
    follow with as many fields, the first of them numbers (boot text before it is not the table)."""
    for k, i in enumerate(data_idx[:200]):
        n = _fields(lines[i])
        if n == 0 or _numeric_row(lines[i]):
            continue
        follow = [lines[j] for j in data_idx[k + 1:k + 6]]
        if not follow:
            return k
        rows = [ln for ln in follow if _fields(ln) == n]
        if len(rows) >= min(3, len(follow)) and any(_numeric_row(ln) for ln in follow[:2]):
            return k
    return 0


def sniff_layout(path: str | os.PathLike, decimal: str | None = None, skip_rows: int | None = None) -> CsvLayout:
    """Read the layout of a CSV file from its first 64 KiB.

    Lines before the header that are no part of the table (a serial monitor's boot text, "CMPS10 init
    ok") are skipped and counted (:attr:`CsvLayout.skipped`): the header is the first line with a
    delimiter that the following lines repeat, with numbers under it. ``skip_rows`` (``--skip-rows N``)
    says instead that the first N lines are not the table.

    Parameters
    ----------
    path : str or os.PathLike
    decimal : {None, ".", ","}
        The decimal mark; None detects it.
    skip_rows : int or None
        Lines at the top of the file that are not the table (None: found from the text).

    Raises
    ------
    LogFormatError
        Empty file, binary data, UTF-16, no header line, a decimal comma with comma delimiters.
    """
    text, enc, ends, lines = _head_lines(path)
    forced = None
    data_idx = [i for i, line in enumerate(lines) if _is_data(line)]
    skipped = 0
    if skip_rows is not None:
        if skip_rows < 0:
            raise UnitError(f"--skip-rows {skip_rows}: a number of lines, >= 0")
        skipped = sum(1 for i in data_idx if i < skip_rows)
        data_idx = [i for i in data_idx if i >= skip_rows]
    if data_idx and re.fullmatch(r"sep=(.)", lines[data_idx[0]].strip()):
        forced = lines[data_idx[0]].strip()[4]
        data_idx = data_idx[1:]
    elif data_idx and skip_rows is None:
        k = _table_start(lines, data_idx)
        skipped, data_idx = k, data_idx[k:]
    if not data_idx:
        raise LogFormatError(f"{path}: no header line (only comments or blank lines)")
    hi = data_idx[0]
    header = lines[hi]
    nxt = lines[data_idx[1]] if len(data_idx) > 1 else ""
    best, best_count = forced or ",", 0 if forced is None else 1
    if forced is None:
        for delim in (",", ";", "\t"):
            c = header.count(delim)
            if c > best_count and (not nxt or nxt.count(delim) == c):
                best, best_count = delim, c
        if best_count == 0:
            for delim in (",", ";", "\t"):
                if header.count(delim) > best_count:
                    best, best_count = delim, header.count(delim)
    names = [n.strip() for n in _row_fields(path, header, best, skipinitialspace=True)]
    spaced = (best + " ") in header or (best + " ") in nxt
    unit_line, units, last = None, {}, hi
    if nxt:
        cells = [c.strip() for c in _row_fields(path, nxt, best, skipinitialspace=True)]
        if cells and not any(_NUMBER.match(c) for c in cells) and any(unit_token(c) for c in cells):
            unit_line, last = data_idx[1] + 1, data_idx[1]
            units = {n: c for n, c in zip(names, cells) if c}
    if decimal is None:
        decimal = "."
        if best != ",":
            sample = [c.strip() for i in data_idx[1 : 1 + 50] if i != last or unit_line is None
                      for c in lines[i].split(best, _SAMPLE_CELLS)[:_SAMPLE_CELLS]]
            if any(_COMMA_DECIMAL.match(c) for c in sample) and not any(_DOT_DECIMAL.match(c) for c in sample):
                decimal = ","
    elif decimal not in (".", ","):
        raise UnitError(f"--decimal {decimal!r}: the decimal mark is '.' or ','")
    if decimal == "," and best == ",":
        raise LogFormatError(f"{path}: decimal commas need another delimiter, but the columns are separated by ','")
    first = data_idx[2 if unit_line else 1] if len(data_idx) > (2 if unit_line else 1) else None
    row_fields = len(_row_fields(path, lines[first], best)) if first is not None else 0
    header_end = len(text[: ends[last] if last < len(ends) else len(text)].encode(
        "cp1252" if enc == "cp1252" else "utf-8")) + (len(_BOM) if enc == "utf-8-sig" else 0)
    return CsvLayout(delimiter=best, names=names, header_line=hi + 1, header_end=header_end, spaced=spaced,
                     decimal=decimal, encoding=enc, unit_line=unit_line, units=units, row_fields=row_fields,
                     skipped=skipped)
