"""Channel sanity: a channel that was found but carries no signal is said loudly, with the fix.

The usual cause is a wrong ``--map``: a gyro mapped to an IMU axis the rig does not turn about
(all zeros), an encoder mapped to a joint that does not move, a column that the logger never
filled. Such a channel would otherwise pass as "held 100 %" and turn into wrong diagnoses
downstream (a gyro that never moves "looks sign-flipped").

* :func:`channel_problem` -- the sentence for one channel's samples, or "" (used by
  :func:`tiltlog.io.align.align_channels`, which puts it into ``ChannelInfo.problem`` and
  ``Log.warnings``);
* :func:`channel_problems` / :func:`require_usable` -- for commands: list them, or raise
  :class:`~tiltlog.errors.UnusableChannel` for the channels a command needs.
"""

from __future__ import annotations

from typing import Sequence

from tiltlog.errors import UnusableChannel
from tiltlog.log import Log

__all__ = ["CHECKED", "channel_problem", "channel_problems", "require_usable"]

#: Channels whose signal every analysis needs (``truth`` is the simulator's and not checked).
CHECKED = ("tilt", "gyro", "encoder")
_UNIT = {"tilt": "deg", "gyro": "deg/s", "encoder": "deg"}


def channel_problem(name: str, source: str, n_samples: int, lo: float, hi: float) -> str:
    """Why a channel cannot be used, with the fix, or ``""``.

    Parameters
    ----------
    name : str
        Channel name (``tilt``, ``gyro``, ``encoder``).
    source : str
        Where it came from (``"column 'gyro'"``, ``"/imu/data.angular_velocity.y"``).
    n_samples : int
        How many samples the channel has.
    lo, hi : float
        The range of its samples (internal units).
    """
    if name not in CHECKED or n_samples == 0 or lo != hi:
        return ""
    what = f"{lo:g} {_UNIT[name]}"
    return (f"{name} is {what} in all {n_samples} samples ({source or 'no source'}): it carries no signal, "
            f"so it is most likely the wrong {'axis' if name == 'gyro' else 'field'}; map the one that moves "
            f"with --map {name}=SOURCE (`tiltlog info LOG --all` lists every field with its range)")


def channel_problems(log: Log) -> dict[str, str]:
    """Channel -> its problem sentence, for the channels of ``log`` that have one."""
    return {c: info.problem for c, info in log.channels.items() if getattr(info, "problem", "")}


def require_usable(log: Log, channels: Sequence[str] = CHECKED) -> None:
    """Raise :class:`~tiltlog.errors.UnusableChannel` when one of ``channels`` carries no signal.

    Commands that compute something from a channel (identify, fuse, report, check) call this;
    ``info`` does not (it shows the problem instead).
    """
    bad = [p for c, p in channel_problems(log).items() if c in channels]
    if bad:
        raise UnusableChannel(f"{log.source + ': ' if log.source else ''}{bad[0]}")
