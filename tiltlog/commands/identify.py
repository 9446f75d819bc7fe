"""``tiltlog identify`` end to end: read the logs, identify one sensor model from them, write the
``[identified]`` table and the Bode figure when asked, print the identification as text or JSON."""

from __future__ import annotations

from typing import Sequence

import click

from tiltlog.commands.session import Loader, check_outputs, output, print_json, warn
from tiltlog.messages import name_once

__all__ = ["identify_command"]


def identify_command(log_paths: Sequence[str], load: Loader, *, as_json: bool = False, params_out: str | None = None,
                 plot_path: str | None = None) -> None:
    """Identify the tilt sensor (delay, lag, bandwidth) and the gyro from ``log_paths`` (one rig).

    Parameters
    ----------
    log_paths : sequence of str
        One log, or several of one rig (each with an encoder): one model fitted to all.
    load : Loader
        The command's channel options.
    as_json : bool
        Print the ``identify --json`` object instead of the text.
    params_out : str, optional
        Write the ``[identified]`` table of a params file here (atomically).
    plot_path : str, optional
        Write the Bode figure here (PNG, atomically).
    """
    from tiltlog import api
    from tiltlog.render.identify_text import format_identification

    check_outputs(list(log_paths), output(params_out), output(plot_path, "--plot"))
    logs = [load(p) for p in log_paths]
    label = ", ".join(log_paths)
    found = api.identify(logs[0] if len(logs) == 1 else logs)
    ident = found.identification
    d = found.to_dict()
    if params_out:
        from tiltlog.io.params_file import write_params
        from tiltlog.paramset import Identified, ParamSet

        write_params(params_out, ParamSet(identified=Identified.from_identification(ident)).to_tables())
    if plot_path:
        from tiltlog.render.bode_plot import plot_bode
        from tiltlog.render.write import write_figure

        write_figure(plot_bode(ident), plot_path)
    for w in ident.warnings:
        warn(name_once(label, w))
    if as_json:
        print_json(d)
    else:
        click.echo(format_identification(d, label))
        if params_out:
            click.echo(f"wrote {params_out}")
        if plot_path:
            click.echo(f"wrote {plot_path}")
