"""What every command shares: the per-invocation message state, loading a log with its channel check,
the outputs check before any work, JSON on stdout.

One invocation of ``tiltlog`` is one session: :data:`SESSION` remembers the file being worked on (an
error without a file name gets that one) and the warnings already printed (each once).
:class:`tiltlog.cli` resets it at the start of every command.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Sequence

import click

from tiltlog.errors import TiltlogError
from tiltlog.messages import clean_message, name_once

__all__ = ["SESSION", "Session", "Loader", "error_text", "warn", "progress", "check_outputs", "output",
           "print_json", "read_paramset", "check_against_log"]


class Session:
    """Per-invocation message state: the file being worked on, the warnings already printed."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget the file and the printed warnings (a new command)."""
        self.current: str | None = None
        self.printed: set[str] = set()


SESSION = Session()


def error_text(message: str) -> str:
    """An error's one line, naming the current file once."""
    return name_once(SESSION.current, message)


def warn(message: str) -> None:
    """Print one warning line on stderr (each distinct warning once per command)."""
    text = clean_message(message)
    if text in SESSION.printed:
        return
    SESSION.printed.add(text)
    click.echo(f"tiltlog: warning: {text}", err=True)


def progress(message: str) -> None:
    """One progress line on stderr."""
    click.echo(f"tiltlog: {message}", err=True)


@dataclass(frozen=True)
class Loader:
    """The channel options of one command (``--map``, ``--unit``, ``--rate``, ``--time-source``,
    ``--decimal``, raw items); calling it reads a log with them.

    Parameters
    ----------
    map_items, unit_items : tuple of str
        ``CHANNEL=SOURCE`` and ``CHANNEL=UNIT`` items as typed.
    rate_hz : float, optional
        The base rate (default: the gyro's).
    time_source : str, optional
        MCAP timestamps: ``header``, ``log`` or ``publish``.
    decimal : str, optional
        The CSV decimal mark (default: detected).
    skip_rows : int, optional
        CSV lines at the top that are not the table (default: found).
    """

    map_items: tuple[str, ...] = ()
    unit_items: tuple[str, ...] = ()
    rate_hz: float | None = None
    time_source: str | None = None
    decimal: str | None = None
    skip_rows: int | None = None

    def spec(self):
        """The parsed :class:`~tiltlog.io.spec.ChannelSpec` (a malformed item raises here, before any file is read)."""
        from tiltlog.io.spec import parse_spec

        return parse_spec(list(self.map_items), list(self.unit_items), self.decimal, self.skip_rows)

    def __call__(self, path: str, *, quiet: bool = False, need: Sequence[str] = ("tilt", "gyro"),
                 optional: Sequence[str] = ("encoder",)):
        """Read ``path``; a channel of ``need`` that carries no signal is an error, one of ``optional`` is left out
        with its warning (:func:`tiltlog.io.sanity.require_usable`; ``need=()``: no check, as ``info``).

        The log's warnings are printed (each once) unless ``quiet``.
        """
        from tiltlog.api import load
        from tiltlog.io.sanity import channel_problems, require_usable

        SESSION.current = str(path)  # errors without a file name get this one
        log = load(path, map=list(self.map_items), unit=list(self.unit_items), rate=self.rate_hz,
                   time_source=self.time_source, decimal=self.decimal, skip_rows=self.skip_rows)
        if need:
            try:
                log = require_usable(log, need, optional=optional)
            except TiltlogError:
                if not quiet:  # the other warnings; the problem itself is the error
                    for w in (w for w in log.warnings if w not in channel_problems(log).values()):
                        warn(name_once(str(path), w))
                raise
        if not quiet:
            for w in log.warnings:
                warn(name_once(str(path), w))
        return log


def output(path, option: str = "-o", **kw):
    """An :class:`~tiltlog.io.outputs.Output` for ``path`` given with ``option`` (None: not asked for)."""
    from tiltlog.io.outputs import Output

    return None if path is None else Output(str(path), option, **kw)


def check_outputs(inputs, *outputs) -> None:
    """Check every output of a command against its inputs before any work (see :mod:`tiltlog.io.outputs`)."""
    from tiltlog.io.outputs import check_outputs as check

    check([i for i in inputs if i is not None], [o for o in outputs if o is not None and o.path is not None])


def print_json(obj) -> None:
    """``obj`` as indented JSON on stdout (numpy scalars and arrays as numbers and lists; no NaN)."""
    click.echo(json.dumps(obj, indent=2, allow_nan=False, default=_json_default))


def _json_default(o):
    import numpy as np

    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def read_paramset(path: str | None):
    """The :class:`~tiltlog.paramset.ParamSet` of a ``--params`` file (None: no file given)."""
    if path is None:
        return None
    from tiltlog.io.params_file import read_params
    from tiltlog.paramset import ParamSet

    return ParamSet.from_tables(read_params(path), source=path)


def check_against_log(log, log_path: str, *, delay=None, skip_s=None, gyro_lag_s=None) -> None:
    """Options that only make sense within the log's length (checked after reading, before any work)."""
    dur = log.duration_s
    if isinstance(delay, int) and delay >= log.n_samples:
        raise TiltlogError(f"{log_path}: --delay {delay} samples is longer than the log "
                           f"({log.n_samples} samples, {dur:.3g} s at {log.sample_rate_hz:g} Hz)")
    if skip_s is not None and skip_s >= dur:
        raise TiltlogError(f"{log_path}: --skip {skip_s:g} s leaves no samples to evaluate (the log lasts {dur:.3g} s)")
    if gyro_lag_s is not None and gyro_lag_s >= dur:
        raise TiltlogError(f"{log_path}: --gyro-lag {gyro_lag_s:g} s is longer than the log ({dur:.3g} s)")
