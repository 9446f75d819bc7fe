"""Readers and writers: CSV and MCAP logs in, one :class:`~tiltlog.log.Log` out.

:func:`load_log` is the one entry point commands use: it reads a file or bag directory with the
reader of its format (:mod:`tiltlog.io.formats`: MCAP by its magic bytes, bags by their layout,
anything else as CSV text), then aligns the channels onto one grid
(:func:`tiltlog.io.align.align_channels`). Input files are only ever opened for reading.
"""

from __future__ import annotations

import os
from pathlib import Path

from tiltlog.io.align import align_channels
from tiltlog.io.formats import Channels, reader_for
from tiltlog.io.spec import ChannelSpec, parse_spec
from tiltlog.log import Log

__all__ = ["load_log", "read_channels", "Channels", "ChannelSpec", "parse_spec", "align_channels"]


def read_channels(
    path: str | os.PathLike, spec: ChannelSpec | None = None, time_source: str | None = None
) -> Channels:
    """Read a log into raw channels, each on its own timestamps, with the reader its format has.

    Parameters
    ----------
    path : str or os.PathLike
        A file or a bag directory, its format decided by content (:func:`tiltlog.io.formats.reader_for`):
        CSV text, MCAP, a rosbag2 directory, ...
    spec : ChannelSpec, optional
        ``--map`` / ``--unit`` choices.
    time_source : {None, "header", "log", "publish"}
        Bags and MCAP only (CSV time comes from its time column; giving one for a CSV is an error).

    Returns
    -------
    Channels
        ``(channels, time_source, warnings)``: dict of str to RawChannel, the :class:`~tiltlog.log.TimeSource`,
        and the list of warnings.

    Raises
    ------
    LogFormatError
        Missing / empty / unreadable file, a format tiltlog does not read, malformed content.
    ChannelNotFound, UnitError
        See the readers.
    """
    # the readers (pandas, the mcap packages) are imported when a file is read, not with the package:
    # ``report`` parses its options and starts reading in a child process before they are needed
    p = Path(path)
    return reader_for(p).read(p, spec or ChannelSpec(), time_source)


def load_log(
    path: str | os.PathLike,
    spec: ChannelSpec | None = None,
    *,
    rate_hz: float | None = None,
    time_source: str | None = None,
    gap_steps: float = 5.0,
) -> Log:
    """Read a log file and put its channels on one grid, the gyro's own samples (see :mod:`tiltlog.io.align`).

    Parameters
    ----------
    path : str or os.PathLike
        CSV or MCAP log.
    spec : ChannelSpec, optional
        ``--map`` / ``--unit`` choices.
    rate_hz : float, optional
        Base rate of the grid (default: the gyro's own rate).
    time_source : {None, "header", "log", "publish"}
        MCAP timestamps to use (default: header stamp when present, else log time).
    gap_steps : float
        A step longer than this many median steps is reported as a gap.

    Returns
    -------
    Log
        With ``source`` = ``str(path)`` and the reader's warnings first.
    """
    raw, tsrc, warnings = read_channels(path, spec, time_source)
    return align_channels(raw, rate_hz=rate_hz, source=str(path), time_source=tsrc,
                          gap_steps=gap_steps, warnings=warnings)
