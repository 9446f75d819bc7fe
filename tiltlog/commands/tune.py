"""``tiltlog tune`` end to end: read the logs to tune on (each with an encoder) and the ``--validate`` logs,
tune each method (:func:`tiltlog.api.tune`), write the params file, print the table as text or JSON."""

from __future__ import annotations

from typing import Sequence

import click

from tiltlog.commands.session import (SESSION, Loader, check_against_log, check_outputs, output, print_json,
                                      progress, read_paramset)
from tiltlog.errors import TiltlogError

__all__ = ["tune_command"]

_WITH_ENCODER = {"need": ("tilt", "gyro", "encoder"), "optional": ()}  # the errors are measured against it


def tune_command(log_paths: Sequence[str], load: Loader, out_path: str, *, methods: Sequence[str] | None = None,
             validate_paths: Sequence[str] = (), params_path: str | None = None, skip_s: float | None = None,
             as_json: bool = False) -> None:
    """Tune each method on ``log_paths`` against the encoder, judged held out; write ``out_path``.

    Parameters
    ----------
    log_paths : sequence of str
        Logs of one rig, each with an encoder.
    load : Loader
        The command's channel options.
    out_path : str
        The params file to write (``[identified]``, one table per method, ``recommended``).
    methods : sequence of str, optional
        The methods to tune (default: every one with searched parameters).
    validate_paths : sequence of str
        Other logs of the rig to measure the tuned parameters on.
    params_path : str, optional
        Take ``[identified]`` from this params file instead of identifying the logs.
    skip_s : float, optional
        Warm-up left out of the errors, seconds.
    as_json : bool
        Print the tuning table as JSON.
    """
    from tiltlog import api
    from tiltlog.io.params_file import write_params

    check_outputs([*log_paths, params_path, *validate_paths], output(out_path))
    paramset = read_paramset(params_path)
    logs = []
    for p in log_paths:
        log = load(p, **_WITH_ENCODER)
        check_against_log(log, p, skip_s=skip_s)
        if log.encoder_deg is None:
            raise TiltlogError(f"{p}: tuning needs an encoder in the log to measure errors against")
        logs.append(log)
    validate = [load(p, **_WITH_ENCODER) for p in validate_paths]
    SESSION.current = log_paths[0]
    found = api.tune(logs, paramset, methods=methods, validate=validate, skip_s=skip_s, progress=progress)
    found = type(found)(found.result, ", ".join(log_paths), tuple(validate_paths))  # labels as the user typed them
    write_params(out_path, found.paramset().to_tables())
    if as_json:
        print_json(found.to_dict())
    else:
        click.echo(found.format())
        click.echo(f"wrote {out_path}")
