"""The one place tiltlog uses private APIs of ``mcap`` and ``mcap-ros2-support`` (STYLE lesson 15).

Two fast paths, each checked here against the installed version and replaced by the public
path when it does not fit (same results, only slower):

* **Skipping message indexes** -- :class:`SkippingStreamReader` overrides mcap's
  ``StreamReader._read_record`` and reads from ``self._stream`` to skip ``MessageIndex``
  records (16 bytes per message) instead of parsing them: they are not used, and parsing
  them entry by entry cost more than the rest of the scan. Public fallback: mcap's
  ``StreamReader`` itself.
* **Parsing ROS 2 message definitions** -- :data:`for_each_msgdef` is
  ``mcap_ros2._dynamic._for_each_msgdef`` (with ``TimeDefinition``), the parser mcap_ros2's
  own decoder uses, so the vectorised CDR reader (:mod:`tiltlog.io.cdr`) reads exactly the
  layout the generic decoder reads. Fallback: every message through ``DecoderFactory``.

:data:`SUPPORTED` is the version range pinned in ``pyproject.toml``; :func:`fast_paths` says
which path is taken, and the tests assert that both fast paths are taken on the installed versions.
"""

from __future__ import annotations

import inspect
import struct
from importlib import metadata

from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.stream_reader import StreamReader

__all__ = ["SUPPORTED", "SkippingStreamReader", "TimeDefinition", "for_each_msgdef", "fast_paths", "stream_reader"]

#: Versions the private paths were written against (also pinned in pyproject.toml).
SUPPORTED = {"mcap": ">=1.1,<1.7", "mcap-ros2-support": ">=0.5,<0.7"}

_OP_MESSAGE_INDEX = int(Opcode.MESSAGE_INDEX)

try:  # the parser the generic decoder uses; without it there is no vectorised CDR path
    from mcap_ros2._dynamic import TimeDefinition, _for_each_msgdef as for_each_msgdef
except ImportError:  # pragma: no cover - other mcap_ros2 versions
    TimeDefinition, for_each_msgdef = None, None


def _can_skip_indexes() -> bool:
    """``StreamReader._read_record(self, opcode, length)`` reading from ``self._stream``, as in mcap 1.x."""
    fn = getattr(StreamReader, "_read_record", None)
    if fn is None:
        return False
    try:
        params = list(inspect.signature(fn).parameters)
    except (TypeError, ValueError):
        return False
    init = getattr(StreamReader.__init__, "__code__", None)
    return params == ["self", "opcode", "length"] and init is not None and "_stream" in init.co_names


_SKIP_OK = _can_skip_indexes()


class SkippingStreamReader(StreamReader):
    """mcap's stream reader, but message index records are skipped rather than parsed.

    The bytes read -- and the error raised when the file ends inside an index record -- are
    those of ``MessageIndex.read``. ``skipped`` counts the records skipped (the tests check it).
    """

    skipped = 0

    def _read_record(self, opcode: int, length: int):
        if opcode != _OP_MESSAGE_INDEX:
            return super()._read_record(opcode, length)
        SkippingStreamReader.skipped += 1
        stream = self._stream
        stream.read2()
        entries = stream.read4()
        want = -(-entries // 16) * 16  # MessageIndex.read reads (u64, u64) pairs until it has passed the entries
        got = stream.read(want) if want else b""
        if len(got) < want:  # the file ends: fail as the 8-byte read that came up short would
            if len(got) % 8 == 0:
                raise EndOfFile()
            struct.unpack("<Q", got[len(got) - len(got) % 8:])
        return None


def stream_reader(f, **kwargs) -> StreamReader:
    """The stream reader to scan with: :class:`SkippingStreamReader` when it fits the installed mcap."""
    return (SkippingStreamReader if _SKIP_OK else StreamReader)(f, **kwargs)


def fast_paths() -> dict[str, bool | str]:
    """Which private fast paths are taken here, and the installed versions (for tests and reports)."""
    def version(name: str) -> str:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:  # pragma: no cover
            return "not installed"

    return {"skip_message_index": _SKIP_OK, "ros2_msgdef_parser": for_each_msgdef is not None,
            "mcap": version("mcap"), "mcap-ros2-support": version("mcap-ros2-support")}
