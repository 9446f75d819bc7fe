"""Readers and writers: CSV and MCAP logs in, one :class:`~tiltlog.log.Log` out.

:func:`load_log` is the one entry point commands use: it reads a file (MCAP by its
magic bytes, anything else as CSV text), then aligns the channels onto one grid
(:func:`tiltlog.io.align.align_channels`). Input files are only ever opened for reading.
"""

from __future__ import annotations

import os
from pathlib import Path

from tiltlog.errors import LogFormatError, UnitError
from tiltlog.io.align import align_channels
from tiltlog.io.spec import ChannelSpec, parse_spec
from tiltlog.log import Log, RawChannel

__all__ = ["load_log", "read_channels", "ChannelSpec", "parse_spec", "align_channels"]


def read_channels(
    path: str | os.PathLike, spec: ChannelSpec | None = None, time_source: str | None = None
) -> tuple[dict[str, RawChannel], str, list[str]]:
    """Read a log file into raw channels, each on its own timestamps.

    Parameters
    ----------
    path : str or os.PathLike
        A CSV or MCAP file (format decided by content, not by name), or a rosbag2
        directory (``metadata.yaml`` + ``.mcap`` files).
    spec : ChannelSpec, optional
        ``--map`` / ``--unit`` choices.
    time_source : {None, "header", "log", "publish"}
        MCAP only (CSV time comes from its time column; giving one for a CSV is an error).

    Returns
    -------
    channels : dict of str to RawChannel
    time_source : str
        Which timestamps were used, for people.
    warnings : list of str

    Raises
    ------
    LogFormatError
        Missing / empty / unreadable file, not a CSV, not an MCAP, malformed content.
    ChannelNotFound, UnitError
        See the readers.
    """
    # the readers (pandas, the mcap packages) are imported when a file is read, not with the package:
    # ``report`` parses its options and starts reading in a child process before they are needed
    from tiltlog.io.csv import read_csv_channels
    from tiltlog.io.mcap import is_mcap, read_mcap_channels

    from tiltlog.io.rosbag2 import is_bag_dir

    p = Path(path)
    if not p.exists():
        raise LogFormatError(f"{path}: no such file")
    if p.is_dir():
        if not is_bag_dir(p):
            raise LogFormatError(f"{path}: a directory, but not a rosbag2 (no metadata.yaml, no .mcap files)")
        return read_mcap_channels(path, spec, time_source)
    if not p.is_file():
        raise LogFormatError(f"{path}: not a file")
    if p.stat().st_size == 0:
        raise LogFormatError(f"{path}: empty file")
    if is_mcap(p):
        return read_mcap_channels(path, spec, time_source)
    if p.suffix.lower() == ".mcap":
        raise LogFormatError(f"{path}: not an MCAP file (bad magic), although it is named .mcap")
    if time_source is not None:
        raise UnitError(f"--time-source {time_source} applies to MCAP logs; {path} is CSV "
                        "(choose its time column with --map time=COLUMN)")
    return read_csv_channels(path, spec)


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
