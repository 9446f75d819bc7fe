"""The pieces a generated C file is made of, and how they become C text.

A :class:`Block` is one stage of the per-sample pipeline (an input correction, a filter core): the
struct fields it keeps, the constants it bakes in, its helper functions, its share of
``tiltlog_filter_init`` / ``tiltlog_filter_step`` and its operation count. Code is written for
``double`` with ``$T`` for the real type; :func:`to_float` turns it into single precision.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

__all__ = ["Block", "Const", "Field", "c_real", "to_float", "render", "state_bytes"]


@dataclass(frozen=True)
class Const:
    """A baked-in constant: ``static const $T name = value;`` (``array`` for a matrix / vector)."""

    name: str
    value: object            # float, or a (nested) list of floats
    comment: str


@dataclass(frozen=True)
class Field:
    """A struct member: ``real`` or ``int``, with array dimensions (C expressions) if any."""

    kind: str                # "real" or "int"
    name: str
    dims: tuple[str, ...] = ()
    count: int = 1           # number of elements (for the state size)
    comment: str = ""


@dataclass(frozen=True)
class Block:
    """One stage of the generated filter (see the module docstring)."""

    name: str
    fields: tuple[Field, ...]
    consts: tuple[Const, ...]
    step: str                               # C statements inside tiltlog_filter_step
    init: str = ""                          # C statements inside tiltlog_filter_init
    helpers: str = ""                       # static functions
    defines: tuple[tuple[str, int, str], ...] = ()   # integer sizes: (name, value, comment)
    ops: int = 0                            # floating-point operations per step, worst case
    ops_note: str = ""
    math: bool = False                      # needs <math.h>
    notes: tuple[str, ...] = field(default=())


def c_real(x: float) -> str:
    """A double literal that round-trips (17 significant digits, always with '.' or an exponent)."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"cannot bake a non-finite constant {x!r} into C")
    s = f"{x:.17g}"
    if not any(c in s for c in ".eE"):
        s += ".0"
    return s


def _array(value) -> str:
    if isinstance(value, (list, tuple)):
        return "{" + ", ".join(_array(v) for v in value) + "}"
    return c_real(value)


def _dims(value) -> str:
    out = ""
    while isinstance(value, (list, tuple)):
        out += f"[{len(value)}]"
        value = value[0]
    return out


def render_const(c: Const) -> str:
    """The C declaration of a constant, with its comment."""
    if isinstance(c.value, (list, tuple)):
        decl = f"static const $T {c.name}{_dims(c.value)} = {_array(c.value)};"
    else:
        decl = f"static const $T {c.name} = {c_real(c.value)};"
    return f"/* {c.comment} */\n{decl}"


def render(text: str, real: str) -> str:
    """Substitute the real type for ``$T`` in C text."""
    return text.replace("$T", real)


_LITERAL = re.compile(r"(?<![\w.])(\d+\.\d*(?:[eE][-+]?\d+)?|\d+[eE][-+]?\d+)(?![\w.])")
_MATH = re.compile(r"\b(cos|sin|tan|atan2)\(")


_COMMENT = re.compile(r"(/\*.*?\*/|\"[^\"\n]*\")", re.S)


def to_float(code: str) -> str:
    """Single precision: every double literal gets an ``f`` suffix, every math call its ``f`` form.

    Comments and string literals are left as they are.
    """
    parts = _COMMENT.split(code)
    for i in range(0, len(parts), 2):
        parts[i] = _MATH.sub(lambda m: m.group(1) + "f(", _LITERAL.sub(lambda m: m.group(1) + "f", parts[i]))
    return "".join(parts)


def state_bytes(fields, real_size: int) -> int:
    """``sizeof(tiltlog_filter)`` on a usual ABI: reals first, then ints (4 bytes), padded to the largest."""
    n_real = sum(f.count for f in fields if f.kind == "real")
    n_int = sum(f.count for f in fields if f.kind == "int")
    size = n_real * real_size + n_int * 4
    align = real_size if n_real else 4
    return -(-size // align) * align
