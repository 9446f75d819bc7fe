"""JSON messages of one topic read column-wise, in bulk (what ``simulate`` writes, Foxglove's JSON channels).

Decoding 3.6 million messages one ``json.loads`` at a time costs minutes and gigabytes of
dicts. Messages on one channel almost always share one shape: the same keys in the same order,
only the numbers differing. So the first message is decoded with ``json.loads`` (its numeric
leaves, in document order, name the columns) and every message is checked, with numpy over its
bytes, to be that message with other numbers: outside strings, each maximal run of number
characters that starts like a number is one number, and what remains (the skeleton, a marker
per number) must be the first message's, byte for byte. The numbers are then parsed by
pandas' C parser from one text of ``k`` fields a line (correctly rounded, as ``float()`` of
the ``json.loads`` number: pandas 3's default, ``float_precision="round_trip"`` before it;
integer columns as int64).

Anything else -- a different shape, an escaped quote, ``NaN`` / ``Infinity``, a number that
does not parse, an integer beyond int64 -- returns None, and the caller decodes one message at
a time as before (same values, its errors). Work is done in batches of messages (a few MB of
text at a time), so memory stays bounded whatever the log's length.
"""

from __future__ import annotations

import io
import json

import numpy as np

__all__ = ["first_message", "numeric_leaves", "read_columns"]

_BATCH_BYTES = 4 << 20
_MARK = 1  # a control byte: never unescaped inside a JSON string, never outside one
_NUMBER_CHARS = np.zeros(256, dtype=bool)
_NUMBER_CHARS[list(b"0123456789.+-eE")] = True
_NUMBER_START = np.zeros(256, dtype=bool)
_NUMBER_START[list(b"0123456789-")] = True
_DIGIT = np.zeros(256, dtype=bool)
_DIGIT[list(b"0123456789")] = True


def numeric_leaves(obj, prefix: tuple = ()) -> list[tuple]:
    """The paths of the numbers in a decoded JSON value, in document order (bools are not numbers).

    ``{"stamp": {"sec": 1, "nanosec": 2}, "value": 0.5}`` -> ``[("stamp", "sec"), ("stamp", "nanosec"), ("value",)]``.
    """
    if isinstance(obj, bool):
        return []
    if isinstance(obj, (int, float)):
        return [prefix]
    if isinstance(obj, dict):
        return [p for k, v in obj.items() for p in numeric_leaves(v, (*prefix, k))]
    if isinstance(obj, list):
        return [p for i, v in enumerate(obj) for p in numeric_leaves(v, (*prefix, i))]
    return []


def _skeleton(b: np.ndarray):
    """(skeleton, number mask, run starts, run ends, kept mask) of concatenated JSON texts ``b`` (uint8), or None.

    None: a run of number characters outside strings that is no JSON number's start (``.5``,
    ``+1``, a leading zero) -- the generic decoder says what is wrong with it.
    """
    quote = b == ord('"')
    inside = (np.cumsum(quote, dtype=np.uint8) - quote) & 1  # after an opening quote, up to its closing one
    cand = _NUMBER_CHARS[b]
    cand &= inside == 0
    e = (b | 0x20) == ord("e")
    e[1:] &= ~_DIGIT[b[:-1]]
    cand &= ~e  # an "e" counts in a number only after a digit (not the "e" of true / false)
    starts = np.flatnonzero(cand[1:] & ~cand[:-1]) + 1
    if cand[0]:
        starts = np.concatenate(([0], starts))
    ends = np.flatnonzero(cand[:-1] & ~cand[1:]) + 1
    if cand[-1]:
        ends = np.concatenate((ends, [b.size]))
    first = b[starts]
    if not _NUMBER_START[first].all():
        return None
    lead = np.minimum(starts + (first == ord("-")), b.size - 1)  # the first digit
    zero = (b[lead] == ord("0")) & (lead + 1 < ends) & _DIGIT[b[np.minimum(lead + 1, b.size - 1)]]
    if zero.any():
        return None
    keep = ~cand
    keep[starts] = True
    marked = b.copy()
    marked[starts] = _MARK
    return marked[keep], cand, starts, ends, keep


def read_columns(u8: np.ndarray, start: np.ndarray, size: np.ndarray, first) -> list[np.ndarray] | None:
    """Every numeric leaf of every message, column-wise, or None when the messages do not share a shape.

    Parameters
    ----------
    u8 : numpy.ndarray of uint8
        The buffer holding the messages' bytes.
    start, size : numpy.ndarray of int64, shape (N,)
        Each message's bytes in ``u8``, in the order wanted.
    first : object
        ``json.loads`` of message 0 (its numeric leaves, :func:`numeric_leaves`, are the columns).

    Returns
    -------
    list of numpy.ndarray, or None
        One array per leaf of ``first``, shape (N,): int64 where message 0's number is an
        integer, float64 otherwise.
    """
    import pandas as pd

    n = int(start.shape[0])
    leaves = numeric_leaves(first)
    k = len(leaves)
    if n == 0 or k == 0:
        return None
    t0 = u8[int(start[0]):int(start[0]) + int(size[0])]
    if (t0 == ord("\\")).any():
        return None
    got = _skeleton(t0)
    if got is None:
        return None
    tmpl, _, t_starts, t_ends, _ = got
    if t_starts.size != k:
        return None  # a duplicate key, or a number json.loads reads otherwise
    tokens = [bytes(t0[a:b]) for a, b in zip(t_starts, t_ends)]
    integer = [not any(c in tok for c in b".eE") for tok in tokens]
    dtype = {i: (np.int64 if integer[i] else np.float64) for i in range(k)}
    cols: list[list[np.ndarray]] = [[] for _ in range(k)]
    sizes = size.astype(np.int64)
    ends_c = np.cumsum(sizes)
    lo = 0
    while lo < n:
        base = int(ends_c[lo - 1]) if lo else 0
        hi = max(lo + 1, min(n, int(np.searchsorted(ends_c, base + _BATCH_BYTES, side="right"))))
        got = _batch(u8, start[lo:hi], sizes[lo:hi], tmpl, k, dtype, pd)
        if got is None:
            return None
        for c, v in zip(cols, got):
            c.append(v)
        lo = hi
    return [np.concatenate(c) for c in cols]


def _batch(u8, start, size, tmpl: np.ndarray, k: int, dtype: dict, pd) -> list[np.ndarray] | None:
    m = int(start.shape[0])
    total = int(size.sum())
    offsets = np.concatenate(([0], np.cumsum(size)[:-1]))
    pos = np.repeat(start - offsets, size) + np.arange(total)
    b = u8[pos]
    if (b == ord("\\")).any():
        return None
    got = _skeleton(b)
    if got is None:
        return None
    skel, isnum, starts, ends, keep = got
    if starts.size != m * k or skel.size != m * tmpl.size:
        return None
    per_msg = np.add.reduceat(keep, offsets, dtype=np.int64)  # each message's skeleton is the template's length
    if not (per_msg == tmpl.size).all() or not np.array_equal(skel, np.tile(tmpl, m)):
        return None
    # the numbers as text, k fields a line: each number, then ',' (or '\n' after a message's last)
    sep = np.full(ends.size, ord(","), dtype=np.uint8)
    sep[k - 1::k] = ord("\n")
    out = np.empty(int(isnum.sum()) + ends.size, dtype=np.uint8)
    where_sep = np.arange(ends.size) + np.cumsum(ends - starts)  # each separator's place in ``out``
    is_sep = np.zeros(out.size, dtype=bool)
    is_sep[where_sep] = True
    out[is_sep] = sep
    out[~is_sep] = b[isnum]
    try:
        frame = pd.read_csv(io.BytesIO(out.tobytes()), header=None, names=range(k), dtype=dtype, engine="c",
                            na_filter=False, **_precision(pd))
    except (ValueError, OverflowError, pd.errors.ParserError):
        return None
    if frame.shape != (m, k):
        return None
    return [frame[i].to_numpy() for i in range(k)]


def _precision(pd) -> dict:
    """pandas 3 parses floats correctly rounded by default (and deprecates the option); pandas 2 needs asking."""
    return {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}


def first_message(data: bytes):
    """``json.loads`` of one message (the template), or None when it is not JSON."""
    try:
        return json.loads(data)
    except (ValueError, UnicodeDecodeError):
        return None
