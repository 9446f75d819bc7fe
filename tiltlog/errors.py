"""Exceptions raised by tiltlog.

Every error a user can cause (bad file, bad option, unidentifiable log) is a
:class:`TiltlogError` with a concrete one-line message; the CLI prints it on
stderr and exits with status 2.
"""

__all__ = [
    "TiltlogError",
    "LogFormatError",
    "ChannelNotFound",
    "UnitError",
    "LogTooShort",
    "NotIdentifiable",
    "ParamsError",
    "UnusableChannel",
    "GridTooLarge",
]


class TiltlogError(Exception):
    """Base class of every error tiltlog reports to a user."""


class LogFormatError(TiltlogError):
    """The file is not a readable log (wrong format, malformed line, bad values)."""


class ChannelNotFound(TiltlogError):
    """A required channel, topic or field is not in the log; the message lists what exists."""


class UnitError(TiltlogError):
    """A ``--unit`` or ``--map`` specification cannot be understood."""


class LogTooShort(TiltlogError):
    """The log holds too few samples for the requested analysis."""


class NotIdentifiable(TiltlogError):
    """The motion in the log does not excite the sensor enough to identify it."""


class ParamsError(TiltlogError):
    """A parameter file or parameter value is invalid."""


class UnusableChannel(TiltlogError):
    """A channel was found but holds no signal (constant, e.g. a gyro mapped to an axis that does not move)."""


class GridTooLarge(TiltlogError):
    """The grid a log and its ``--rate`` ask for would not fit in the memory available (the estimate is named)."""
