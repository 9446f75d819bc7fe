"""Vectorised reading of chosen fields from many ROS 2 CDR messages at once.

The generic decoder (:mod:`mcap_ros2`) builds one Python object per message; this
module reads one numeric field (and ``header.stamp``) from all messages of a topic
with numpy, and gives exactly the numbers the generic decoder gives.

How: the message definition -- parsed by mcap_ros2's own parser, so both paths read
the same layout -- is compiled into a short list of operations. Fields of fixed
size between two variable-length fields form one *run*; since every alignment
(1, 2, 4, 8) divides 8, where a run's fields land depends only on the offset modulo
8 at which the run starts, so a run is one table of 8 shifts. Variable-length
fields are strings (uint32 length including the NUL, then the bytes), sequences
(uint32 count, elements aligned to their size when there is at least one) and
sequences of strings (one vectorised step per element index). Offsets are relative
to the end of the 4-byte encapsulation header; byte order is per message (bit 0 of
its second header byte), as in :class:`mcap_ros2._cdr.CdrReader`.

Anything this module cannot vouch for -- a type outside :data:`FAST_TYPES`, a
construct it does not compile (wstring, sequences of messages), a field that is not
a number, a message that is too short, an index past a sequence's end, a string that
is not ASCII -- gives ``None``, and the caller decodes with mcap_ros2, whose result
(or error) is then the answer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from tiltlog.io.mcap_private import TimeDefinition
from tiltlog.io.mcap_private import for_each_msgdef as _for_each_msgdef

__all__ = ["FAST_TYPES", "Layout", "compile_layout", "has_stamp", "read_at", "read_fields"]

#: Schemas read by the vectorised path (others always use the generic decoder).
FAST_TYPES = frozenset({
    "std_msgs/msg/Float64", "std_msgs/msg/Float32", "sensor_msgs/msg/Imu",
    "sensor_msgs/msg/JointState", "geometry_msgs/msg/Vector3Stamped",
})
#: numpy type codes of the CDR primitives (``byte`` and ``bool`` read as uint8, ``char`` as int8).
_CODE = {"bool": "u1", "byte": "u1", "char": "i1", "int8": "i1", "uint8": "u1", "int16": "i2", "uint16": "u2",
         "int32": "i4", "uint32": "u4", "int64": "i8", "uint64": "u8", "float32": "f4", "float64": "f8"}
#: Longest fixed array / most strings in a string sequence the compiler or reader unrolls.
_MAX_UNROLL = 4096
_MAX_STRINGS = 256


class _Unsupported(Exception):
    pass


@dataclass(frozen=True)
class _Leaf:
    """A primitive in a fixed run: at ``offset_before(op) + table[offset_before(op) % 8]``."""
    type: str
    op: int
    table: tuple[int, ...]


@dataclass(frozen=True)
class _Seq:
    """A sequence of primitives, the ``op``-th operation."""
    type: str
    op: int


class _Str:
    """A string (not a number: never read by the fast path)."""


@dataclass
class Layout:
    """A compiled message definition: operations, and the field tree for paths.

    ``packed``: ROS 1 serialization (no encapsulation header, no alignment, little-endian, string
    lengths without the NUL) instead of CDR.
    """
    ops: list
    root: dict
    packed: bool = False


class _Compiler:
    def __init__(self, msgdefs, packed: bool = False):
        self.msgdefs = msgdefs
        self.packed = packed
        self.ops: list = []
        self.cur = list(range(8))  # simulated offset of the current run, one per start residue

    def _close(self):
        self.ops.append(("fixed", tuple(c - r for r, c in enumerate(self.cur))))
        self.cur = list(range(8))

    def prim(self, type_: str) -> _Leaf:
        size = int(_CODE[type_][1])
        if not self.packed:
            self.cur = [c + (-c % size) for c in self.cur]
        leaf = _Leaf(type_, len(self.ops), tuple(c - r for r, c in enumerate(self.cur)))
        self.cur = [c + size for c in self.cur]
        return leaf

    def variable(self, kind: str, *args):
        self._close()
        self.ops.append((kind, *args))
        return len(self.ops) - 1

    def struct(self, msgdef, depth: int = 0) -> dict:
        if depth > 32:
            raise _Unsupported("nesting")
        if not msgdef.fields:
            self.prim("uint8")  # the generic decoder reads one byte for an empty message
        out: dict = {}
        for fld in msgdef.fields:
            t = fld.type
            fixed = t.is_array and t.is_fixed_size_array() and t.array_size is not None
            if fixed and t.array_size > _MAX_UNROLL:
                raise _Unsupported("long array")
            if not t.is_primitive_type():
                nested = self.msgdefs.get(f"{t.pkg_name}/{t.type}")
                if nested is None or (t.is_array and not fixed):
                    raise _Unsupported(t.type)
                out[fld.name] = (tuple(self.struct(nested, depth + 1) for _ in range(t.array_size)) if fixed
                                 else self.struct(nested, depth + 1))
            elif t.type == "string":
                if fixed:
                    out[fld.name] = tuple(self.string() for _ in range(t.array_size))
                elif t.is_array:
                    self.variable("strings")
                    out[fld.name] = _Str()
                else:
                    out[fld.name] = self.string()
            elif t.type not in _CODE:
                raise _Unsupported(t.type)  # wstring, time, duration: the generic decoder raises
            elif fixed:
                out[fld.name] = tuple(self.prim(t.type) for _ in range(t.array_size))
            elif t.is_array:
                out[fld.name] = _Seq(t.type, self.variable("seq", int(_CODE[t.type][1])))
            else:
                out[fld.name] = self.prim(t.type)
        return out

    def string(self) -> _Str:
        self.variable("string")
        return _Str()


def compile_layout(schema_name: str, schema_text: str, packed: bool = False) -> Layout | None:
    """Compile a ROS 2 message definition (``.msg`` text as in MCAP), or None when not supported.

    ``packed``: for messages in ROS 1 serialization (the definition's ``time`` written as
    ``builtin_interfaces/Time``: two 32-bit fields in both).
    """
    if _for_each_msgdef is None or schema_name not in FAST_TYPES:
        return None
    msgdefs = {"builtin_interfaces/Time": TimeDefinition, "builtin_interfaces/Duration": TimeDefinition}

    def keep(name, short, msgdef):
        msgdefs[name] = msgdef
        msgdefs[short] = msgdef

    try:
        _for_each_msgdef(schema_name, schema_text, keep)
        comp = _Compiler(msgdefs, packed)
        root = comp.struct(msgdefs[schema_name])
        comp._close()
    except Exception:
        return None
    return Layout(comp.ops, root, packed)


def _node(layout: Layout, tokens: list):
    obj = layout.root
    for i, tok in enumerate(tokens):
        if isinstance(obj, dict) and isinstance(tok, str) and tok in obj:
            obj = obj[tok]
        elif isinstance(obj, tuple) and isinstance(tok, int) and tok < len(obj):
            obj = obj[tok]
        elif isinstance(obj, _Seq) and isinstance(tok, int) and i == len(tokens) - 1:
            return obj, tok
        else:
            return None, None
    return obj, None


def has_stamp(layout: Layout) -> bool:
    """True when a decoded message would have ``header.stamp.sec``."""
    return _node(layout, ["header", "stamp", "sec"])[0] is not None


def read_at(u8: np.ndarray, pos: np.ndarray, code: str) -> np.ndarray:
    """Little-endian values of numpy type ``code`` (e.g. ``"u4"``) at byte offsets ``pos`` of ``u8``; a copy."""
    width = int(code[1])
    if pos.size == 0:
        return np.zeros(0, dtype="<" + code)
    return sliding_window_view(u8, width)[pos].view("<" + code)[:, 0]


def _gather(u8: np.ndarray, pos: np.ndarray, code: str, little: np.ndarray, all_little: bool) -> np.ndarray:
    width = int(code[1])
    if width == 1 or all_little:
        return read_at(u8, pos, code)
    raw = sliding_window_view(u8, width)[pos]
    raw[~little] = raw[~little, ::-1]
    return raw.view("<" + code)[:, 0]


def _ascii(u8: np.ndarray, pos: np.ndarray, length: np.ndarray) -> bool:
    """True when every string (``length`` bytes at ``pos``) is ASCII, so it decodes as UTF-8."""
    keep = length > 0
    pos, length = pos[keep], length[keep]
    for n in np.unique(length).tolist():
        if sliding_window_view(u8, n)[pos[length == n]].max() >= 0x80:
            return False
    return True


def read_fields(layout: Layout, u8: np.ndarray, start: np.ndarray, size: np.ndarray, value: list,
                stamp: bool) -> tuple[np.ndarray, np.ndarray | None] | None:
    """Read one numeric field (and optionally ``header.stamp``) from many messages.

    Parameters
    ----------
    layout : Layout
        From :func:`compile_layout`.
    u8 : numpy.ndarray of uint8
        A buffer holding the messages.
    start, size : numpy.ndarray of int64, shape (n,)
        Where each message (its CDR bytes, header included) starts in ``u8``, and its length.
    value : list of str or int
        Field path tokens, e.g. ``["angular_velocity", "y"]`` or ``["position", 0]``.
    stamp : bool
        Also read ``header.stamp`` as integer nanoseconds.

    Returns
    -------
    (values, stamp_ns) or None
        values : float64, shape (n,), as ``float()`` of the decoded field; stamp_ns : int64
        or None. None when the generic decoder must decide (see the module docstring).
    """
    n = start.shape[0]
    leaf, index = _node(layout, value)
    if n == 0 or not isinstance(leaf, (_Leaf, _Seq)) or isinstance(leaf, _Seq) != (index is not None):
        return None
    stamps = []
    if stamp:
        for name in ("sec", "nanosec"):
            s = _node(layout, ["header", "stamp", name])[0]
            if not (isinstance(s, _Leaf) and _CODE[s.type][0] in "iu" and int(_CODE[s.type][1]) <= 4):
                return None
            stamps.append(s)
    packed = layout.packed
    head = 0 if packed else 4  # the CDR encapsulation header
    if size.min() < head:
        return None
    base, body = start + head, size - head
    little = np.ones(n, dtype=bool) if packed else (u8[start + 1] & 1) == 1
    all_little = bool(little.all())
    need = {leaf.op, *(s.op for s in stamps)}
    off = np.zeros(n, dtype=np.int64)
    before, seqs, strings = {}, {}, []
    pad4 = 0 if packed else 3
    nul = 0 if packed else 1  # CDR counts a string's NUL in its length, ROS 1 does not

    def count(off):
        off = off + (-off & pad4)
        if (off + 4 > body).any():
            return None, None
        return off + 4, _gather(u8, base + off, "u4", little, all_little).astype(np.int64)

    for k, op in enumerate(layout.ops):
        if k in need:
            before[k] = off
        if op[0] == "fixed":
            shift = np.asarray(op[1], dtype=np.int64)
            off = off + (shift[0] if (shift == shift[0]).all() else shift[off & 7])
            continue
        off, cnt = count(off)
        if off is None:
            return None
        if op[0] == "string":
            strings.append((base + off, cnt - nul))
            off = off + cnt
        elif op[0] == "seq":
            item = op[1]
            if item > 1 and not packed:
                off = np.where(cnt > 0, off + (-off & (item - 1)), off)
            seqs[k] = (off, cnt)
            off = off + cnt * item
        else:  # a sequence of strings
            if (off + 4 * cnt > body).any() or cnt.max() > _MAX_STRINGS:
                return None
            off = off.copy()
            for j in range(int(cnt.max())):
                sel = np.flatnonzero(cnt > j)
                o = off[sel]
                o = o + (-o & pad4)
                if (o + 4 > body[sel]).any():
                    return None
                c = _gather(u8, base[sel] + o, "u4", little[sel], all_little).astype(np.int64)
                strings.append((base[sel] + o + 4, c - nul))
                off[sel] = o + 4 + c
        if (off > body).any():
            return None
    if (off > body).any() or not all(_ascii(u8, p, ln) for p, ln in strings):
        return None

    def at(leaf_: _Leaf) -> np.ndarray:
        o = before[leaf_.op]
        table = np.asarray(leaf_.table, dtype=np.int64)
        return base + o + (table[0] if (table == table[0]).all() else table[o & 7])

    if isinstance(leaf, _Seq):
        first, cnt = seqs[leaf.op]
        if (cnt <= index).any():
            return None  # the generic decoder names the message and the length
        pos = base + first + index * int(_CODE[leaf.type][1])
    else:
        pos = at(leaf)
    raw = _gather(u8, pos, _CODE[leaf.type], little, all_little)
    vals = (raw != 0).astype(np.float64) if leaf.type == "bool" else raw.astype(np.float64)
    stamp_ns = None
    if stamp:
        sec, nsec = (_gather(u8, at(s), _CODE[s.type], little, all_little).astype(np.int64) for s in stamps)
        stamp_ns = sec * 1_000_000_000 + nsec
    return vals, stamp_ns
