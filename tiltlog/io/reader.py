"""The reader interface every input format implements (the registry of formats: :mod:`tiltlog.io.formats`).

A reader knows one kind of input. It can tell whether a path is its kind (:meth:`Reader.sniff`), which
files the input consists of (:meth:`Reader.files`: every file a command must never write to), read the
mapped channels (:meth:`Reader.read`, giving :class:`Channels`), list every topic / field / column
(:meth:`Reader.listing`, behind ``tiltlog info --all``), and says which ``--time-source`` values it
offers (:attr:`Reader.time_sources`).
"""

from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple, Protocol, runtime_checkable

from tiltlog.errors import UnitError
from tiltlog.log import RawChannel, TimeSource

if TYPE_CHECKING:
    from tiltlog.io.inventory import TopicListing
    from tiltlog.io.spec import ChannelSpec

__all__ = ["Reader", "Channels", "CONVERTER_HINT", "check_time_source"]

#: What ``tiltlog`` says when it meets a robot-log format it does not read.
CONVERTER_HINT = "convert it to MCAP with `rosbags-convert --src IN --dst OUT --dst-storage mcap` (pip install rosbags)"


class Channels(NamedTuple):
    """What a reader read: the channels on their own clocks, the time source, and the warnings.

    (This module's annotations are evaluated, not postponed: a NamedTuple's generated ``__new__`` cannot resolve
    postponed names, and the API reference reads its signature.)"""

    channels: dict[str, RawChannel]
    time_source: TimeSource
    warnings: list[str]


@runtime_checkable
class Reader(Protocol):
    """One input format.

    Attributes
    ----------
    name : str
        Short name (``"csv"``, ``"mcap"``, ``"rosbag2"``, ``"rosbag1"``).
    title : str
        For people: ``"rosbag2 (sqlite3 or MCAP storage, split, compressed)"``.
    time_sources : tuple
        The ``--time-source`` values it accepts (``None`` = its default).
    """

    name: str
    title: str
    time_sources: tuple[str | None, ...]

    def sniff(self, path: Path) -> bool:
        """True when ``path`` (an existing file or directory) is this reader's kind. Reads a few bytes at most."""
        ...

    def files(self, path: Path) -> list[Path]:
        """Every file the input consists of (a bag directory: its metadata and storage files)."""
        ...

    def read(self, path: Path, spec: "ChannelSpec", time_source: str | None) -> Channels:
        """The mapped (or discovered) channels, each on its own timestamps, in internal units."""
        ...

    def listing(self, path: Path, spec: "ChannelSpec") -> "list[TopicListing]":
        """Every topic and numeric field (or column), for ``info --all``."""
        ...


def check_time_source(reader: Reader, path, time_source) -> None:
    """Raise :class:`~tiltlog.errors.UnitError` when ``reader`` does not offer ``time_source``."""
    if time_source not in reader.time_sources:
        offered = [t for t in reader.time_sources if t is not None]
        if offered:
            raise UnitError(f"time source {time_source!r}: choose {', '.join(offered[:-1])} or {offered[-1]}")
        raise UnitError(f"--time-source {time_source} applies to MCAP and ROS bags; {path} is CSV "
                        "(choose its time column with --map time=COLUMN)")
