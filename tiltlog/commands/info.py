"""``tiltlog info`` end to end: read a log (no channel check: its problems are part of the summary), list
every topic / field / column with ``--all``, print the summary as text or JSON."""

from __future__ import annotations

import click

from tiltlog.commands.session import Loader, print_json, warn
from tiltlog.errors import TiltlogError
from tiltlog.messages import name_once

__all__ = ["info_command"]


def info_command(log_path: str, load: Loader, *, as_json: bool = False, list_all: bool = False) -> None:
    """Print what is in ``log_path``: channels, sources, units, rates, gaps, held samples, saturation, warnings.

    Parameters
    ----------
    log_path : str
        The log.
    load : Loader
        The command's channel options.
    as_json : bool
        One JSON object on stdout (the warnings on stderr) instead of the text.
    list_all : bool
        Also list every topic and numeric field (or CSV column); printed even when the channels
        cannot be found (then the error follows).
    """
    from tiltlog.render.info_text import format_listing, format_summary, listing_dicts, log_summary

    listing = None
    if list_all:
        from tiltlog.io.formats import list_log

        listing = list_log(log_path, load.spec())
    try:
        log = load(log_path, quiet=True, need=())  # warnings and problems are part of the summary
    except TiltlogError:
        if listing is None:
            raise
        click.echo(format_listing(listing))  # what is there helps most when the channels are not found
        raise
    summary = log_summary(log)
    if listing is not None:
        summary["all"] = listing_dicts(listing)
    if as_json:
        for w in log.warnings:
            warn(name_once(log_path, w))
        print_json(summary)
    else:
        click.echo(format_summary(summary) + ("" if listing is None else "\n" + format_listing(listing)))
