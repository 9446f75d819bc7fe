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

from dataclasses import replace
from typing import Sequence

import numpy as np

from tiltlog.errors import UnusableChannel
from tiltlog.log import Log

__all__ = ["ABSURD", "CHECKED", "absurd_mask", "channel_problem", "channel_problems", "require_usable"]

#: Channels whose signal every analysis needs (``truth`` is the simulator's and not checked).
CHECKED = ("tilt", "gyro", "encoder")
_UNIT = {"tilt": "deg", "gyro": "deg/s", "encoder": "deg", "truth": "deg"}

#: Channels a Log can be without (tilt and gyro it cannot).
_DROPPABLE = ("encoder",)

#: Magnitudes no sensor of the rig reads (internal units): 1e6 deg/s is 2800 turns a second, 1e6 deg of
#: tilt 2800 turns; an encoder may count turns, so 1e9 deg. A value beyond is a corrupt cell or a wrong
#: ``--unit``, and left in it overflows every sum of squares downstream (1e308**2 = inf).
ABSURD = {"tilt": 1e6, "gyro": 1e6, "encoder": 1e9, "truth": 1e9}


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


def absurd_mask(name: str, values) -> tuple[np.ndarray, str]:
    """Which (finite) samples of channel ``name`` are beyond :data:`ABSURD`, and the warning for them.

    Returns the boolean mask and ``""`` when there are none; :func:`tiltlog.io.align.align_channels`
    drops those samples with the warning; an all-absurd channel is an error with that sentence.
    """
    v = np.asarray(values, dtype=float)
    limit = ABSURD.get(name)
    if limit is None:
        return np.zeros(v.shape, dtype=bool), ""
    with np.errstate(invalid="ignore"):
        bad = np.abs(v) > limit
    if not bad.any():
        return bad, ""
    worst = float(np.max(np.abs(v[bad])))
    how = f"all {v.size} samples" if bad.all() else f"{int(bad.sum())} of {v.size} samples"
    return bad, (f"{name}: {how} beyond {limit:g} {_UNIT[name]} in magnitude (up to {worst:.3g}: no sensor reads "
                 f"that; a corrupt value, or the wrong --unit {name}=?)" + ("" if bad.all() else "; dropped"))


def channel_problems(log: Log) -> dict[str, str]:
    """Channel -> its problem sentence, for the channels of ``log`` that have one."""
    return {c: info.problem for c, info in log.channels.items() if getattr(info, "problem", "")}


def require_usable(log: Log, channels: Sequence[str] = CHECKED, *, optional: Sequence[str] = ()) -> Log:
    """The log a command may compute from: refuse a needed channel that carries no signal, drop an optional one.

    Commands that compute something from a channel (identify, fuse, report, check, tune) call this;
    ``info`` does not (it shows the problem instead).

    Parameters
    ----------
    log : Log
    channels : sequence of str
        Channels the command needs: one that carries no signal raises.
    optional : sequence of str
        Channels it can do without (the encoder of ``fuse`` / ``identify`` / ``report``): one that
        carries no signal is left out of the returned log, and its warning in ``Log.warnings`` says so.

    Returns
    -------
    Log
        ``log`` itself, or a copy without the optional channels that carry no signal.

    Raises
    ------
    UnusableChannel
        A channel of ``channels`` carries no signal (the message names it and the fix).
    """
    problems = channel_problems(log)
    bad = [p for c, p in problems.items() if c in channels]
    if bad:
        raise UnusableChannel(f"{log.source + ': ' if log.source else ''}{bad[0]}")
    drop = [c for c in problems if c in optional and c not in channels and c in _DROPPABLE]
    if not drop:
        return log
    said = {problems[c]: problems[c] + f"; {c} left out of this run (nothing is measured against it)" for c in drop}
    return replace(
        log,
        channels={c: i for c, i in log.channels.items() if c not in drop},
        gaps=tuple(g for g in log.gaps if g.channel not in drop),
        warnings=tuple(said.get(w, w) for w in log.warnings),
        **{f"{c}_deg": None for c in drop},
    )
