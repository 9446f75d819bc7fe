"""Input formats: one :class:`~tiltlog.io.reader.Reader` per container kind, and the one registry every command uses.

A reader (the protocol: :mod:`tiltlog.io.reader`) knows one kind of input (a CSV text log, an MCAP
file or rosbag2 MCAP directory, a rosbag2 sqlite3 or compressed bag, a ROS 1 bag, ...): whether a path
is its kind, which files the input consists of, the mapped channels, the listing for ``info --all``,
the ``--time-source`` values it offers.

:data:`READERS` is the registry, in the order the kinds are tried; :func:`reader_for` picks the
reader of a path (or raises the one-line error that says why none fits). ``tiltlog.io.read_channels``
(every command) and :func:`list_log` (``info --all``) both go through it.

Adding an input format: write a reader (a class with the attributes and methods of ``Reader``),
usually by turning the container into :class:`tiltlog.io.topics.TopicColumns` and handing them to
:func:`tiltlog.io.mcap.read_topic_channels`; add it to :data:`READERS` (see docs/ARCHITECTURE.md,
"Adding an input format").
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

from tiltlog.errors import LogFormatError
from tiltlog.io.bags import Rosbag1Reader, Rosbag2Reader, ZstdMcapReader
from tiltlog.io.reader import CONVERTER_HINT, Channels, Reader, check_time_source
from tiltlog.log import TimeSource

if TYPE_CHECKING:
    from tiltlog.io.inventory import TopicListing
    from tiltlog.io.spec import ChannelSpec

__all__ = ["TimeSource", "Channels", "Reader", "READERS", "reader_for", "input_files", "list_log", "CONVERTER_HINT"]

class CsvReader:
    """CSV / text logs (the fallback for any other regular file)."""

    name = "csv"
    title = "CSV / text log (time column + channel columns)"
    time_sources = (None,)

    def sniff(self, path: Path) -> bool:
        return path.is_file()

    def files(self, path: Path) -> list[Path]:
        return [path]

    def read(self, path, spec, time_source) -> Channels:
        from tiltlog.io.csv import read_csv_channels

        check_time_source(self, path, time_source)
        chans, tsrc, warnings = read_csv_channels(path, spec)
        return Channels(chans, tsrc, warnings)

    def listing(self, path, spec):
        from tiltlog.io.inventory import csv_listing

        return csv_listing(path, spec)


class McapReader:
    """An MCAP file (JSON or ROS 2 CDR messages), or a rosbag2 directory in MCAP storage."""

    name = "mcap"
    title = "MCAP file, or rosbag2 directory with MCAP storage (split: NAME_0.mcap, NAME_1.mcap, ...)"
    time_sources = (None, "header", "log", "publish")

    def sniff(self, path: Path) -> bool:
        from tiltlog.io.mcap import is_mcap
        from tiltlog.io.rosbag2 import is_mcap_bag_dir

        if path.is_dir():
            return is_mcap_bag_dir(path)
        return is_mcap(path)

    def files(self, path: Path) -> list[Path]:
        from tiltlog.io.rosbag2 import bag_dir_files

        return bag_dir_files(path) if path.is_dir() else [path]

    def read(self, path, spec, time_source) -> Channels:
        from tiltlog.io.mcap import read_mcap_channels

        check_time_source(self, path, time_source)
        chans, tsrc, warnings = read_mcap_channels(path, spec, time_source)
        return Channels(chans, tsrc, warnings)

    def listing(self, path, spec):
        from tiltlog.io.inventory import topic_listing
        from tiltlog.io.mcap_scan import scan_files
        from tiltlog.io.rosbag2 import bag_files

        topics, _, _ = scan_files(bag_files(path) if path.is_dir() else [path])
        return topic_listing(topics)


#: Every input format, in the order they are tried (CSV last: any other regular file is read as text).
READERS: list[Reader] = [McapReader(), Rosbag2Reader(), Rosbag1Reader(), ZstdMcapReader(), CsvReader()]


def _refuse(path: Path) -> None:
    """The one-line error for a path no reader takes (or None when a reader may still take it)."""
    if not path.exists():
        raise LogFormatError(f"{path}: no such file")
    if path.is_dir():
        from tiltlog.io.rosbag2 import bag_storage

        storage, mode = bag_storage(path)
        if storage is not None or mode is not None:
            how = f"{storage} storage" + (f", {mode} compression" if mode else "")
            raise LogFormatError(f"{path}: a rosbag2 with {how}, which tiltlog does not read; {CONVERTER_HINT}")
        raise LogFormatError(f"{path}: a directory, but not a rosbag2 (no metadata.yaml, no .mcap or .db3 files)")
    if not path.is_file():
        raise LogFormatError(f"{path}: not a file")
    if path.stat().st_size == 0:
        raise LogFormatError(f"{path}: empty file")
    if path.suffix.lower() == ".mcap":
        raise LogFormatError(f"{path}: not an MCAP file (bad magic), although it is named .mcap")


def reader_for(path: str | os.PathLike) -> Reader:
    """The reader of ``path``: the first of :data:`READERS` whose :meth:`~Reader.sniff` takes it.

    Raises
    ------
    LogFormatError
        No such file, an empty file, a directory that is not a bag, a ``.mcap`` without the magic.
    """
    p = Path(path)
    if not p.exists() or (p.is_file() and p.stat().st_size == 0):
        _refuse(p)
    for reader in READERS:
        if reader.name != "csv" and reader.sniff(p):
            return reader
    _refuse(p)
    return next(r for r in READERS if r.name == "csv")


def input_files(path: str | os.PathLike) -> list[Path]:
    """Every file an input consists of (a CSV or MCAP: itself; a bag directory: its metadata and storage files).

    Commands use it to refuse an output that would overwrite any of them. A path no reader takes is
    itself (so that the error comes from reading it, later).
    """
    p = Path(path)
    try:
        return reader_for(p).files(p)
    except (LogFormatError, OSError):
        return [p]


def list_log(path: str | os.PathLike, spec: "ChannelSpec | None" = None) -> "list[TopicListing]":
    """Every topic and numeric field of a bag or MCAP log, or every column of a CSV (``info --all``).

    Raises
    ------
    LogFormatError
        The input cannot be read (see the readers).
    """
    from tiltlog.io.spec import ChannelSpec

    p = Path(path)
    return reader_for(p).listing(p, spec or ChannelSpec())


def describe_formats(readers: Sequence[Reader] = ()) -> Mapping[str, str]:
    """``{name: title}`` of the registered readers (for help texts and the README)."""
    return {r.name: r.title for r in (readers or READERS)}
