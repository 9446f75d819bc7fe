"""``tiltlog export`` end to end: read the params file (and ``--log``), build the C99 filter of one method through the
one resolution (:mod:`tiltlog.export`), write ``PREFIX_filter.h`` / ``.c`` atomically, print its state size and cost
and, on stderr, what the firmware engineer must know (no gyro rail)."""

from __future__ import annotations

import click

from tiltlog.commands.session import Loader, check_outputs, output, read_paramset, warn

__all__ = ["export_command"]


def export_command(params_path: str, out_dir: str, *, method: str | None = None, single: bool = False,
                   rate_hz: float | None = None, gyro_range_dps: float | None = None, log_path: str | None = None,
                   load: Loader | None = None, prefix: str = "tiltlog") -> None:
    """Write the params file's filter as C99 into ``out_dir``.

    Parameters
    ----------
    params_path : str
        A params file from ``identify`` / ``tune``.
    out_dir : str
        The directory for ``PREFIX_filter.h`` and ``PREFIX_filter.c``.
    method : str, optional
        An exportable method (default: the file's ``recommended``, else ``paper``).
    single : bool
        Every type ``float`` instead of ``double``.
    rate_hz : float, optional
        ``--rate``: the MCU loop's rate (default the log's with ``--log``, else the file's).
    gyro_range_dps : float, optional
        ``--gyro-range``: the gyro's datasheet rail, deg/s.
    log_path : str, optional
        ``--log``: take this log's evidence as ``fuse LOG --params`` does (read with ``load``'s channel options).
    prefix : str
        The symbols' prefix (``PREFIX_filter_step``, ...).
    """
    from tiltlog.export import export_filter, write_export

    names = (f"{prefix}_filter.h", f"{prefix}_filter.c")
    check_outputs([params_path, log_path], output(out_dir, is_dir=True, members=names))
    paramset = read_paramset(params_path)
    log = None
    if log_path is not None:
        log = (load or Loader())(log_path)
    exported = export_filter(paramset, method, single=single, sample_rate_hz=rate_hz, log=log,
                             gyro_range_dps=gyro_range_dps, prefix=prefix)
    for w in exported.warnings:
        warn(w)
    paths = write_export(exported, out_dir)
    click.echo(f"exported {exported.method} ({exported.real}, {exported.sample_rate_hz:.9g} Hz): state "
               f"{exported.state_bytes} bytes, about {exported.ops_per_step} floating-point operations per step")
    for note in exported.ops_notes:
        click.echo(f"  {note}")
    for path in paths:
        click.echo(f"wrote {path}")
