"""``tiltlog export`` end to end: read the params file, build the C99 filter of one method at its sample rate
(:mod:`tiltlog.export`), write ``tiltlog_filter.h`` / ``.c`` atomically, print its state size and cost."""

from __future__ import annotations

import click

from tiltlog.commands.session import check_outputs, output, read_paramset

__all__ = ["export_command"]


def export_command(params_path: str, out_dir: str, *, method: str | None = None, single: bool = False) -> None:
    """Write the params file's filter as C99 into ``out_dir``.

    Parameters
    ----------
    params_path : str
        A params file from ``identify`` / ``tune`` (its ``[identified]`` sample rate is baked in).
    out_dir : str
        The directory for ``tiltlog_filter.h`` and ``tiltlog_filter.c`` (it must exist).
    method : str, optional
        An exportable method (default: the file's ``recommended``, else ``paper``).
    single : bool
        Every type ``float`` instead of ``double``.
    """
    from tiltlog.export import export_filter, write_export

    check_outputs([params_path], output(out_dir, is_dir=True, members=("tiltlog_filter.h", "tiltlog_filter.c")))
    exported = export_filter(read_paramset(params_path), method, single=single)
    paths = write_export(exported, out_dir)
    click.echo(f"exported {exported.method} ({exported.real}, {exported.sample_rate_hz:g} Hz): state "
               f"{exported.state_bytes} bytes, about {exported.ops_per_step} floating-point operations per step")
    for note in exported.ops_notes:
        click.echo(f"  {note}")
    for path in paths:
        click.echo(f"wrote {path}")
