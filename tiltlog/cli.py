"""The ``tiltlog`` command line: thin click commands that parse options, call one function, print or write.

Exit status: 0 success, 1 ``check`` found a regression, 2 a :class:`~tiltlog.errors.TiltlogError`
(bad input, bad option; one line on stderr), 3 an internal error (a bug: one line on stderr,
the traceback with ``TILTLOG_DEBUG=1``).
"""

from __future__ import annotations

import functools
import json
import os
import sys
import traceback

import click

from tiltlog.errors import TiltlogError

__all__ = ["main", "cli"]


class _Group(click.Group):
    """A click group that turns a TiltlogError into one line on stderr and exit status 2."""

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except TiltlogError as exc:
            click.echo(f"tiltlog: error: {exc}", err=True)
            ctx.exit(2)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise
        except KeyboardInterrupt:
            click.echo("tiltlog: interrupted", err=True)
            ctx.exit(130)
        except Exception as exc:  # a bug: still one line, traceback on request
            if os.environ.get("TILTLOG_DEBUG"):
                traceback.print_exc()
            click.echo(
                f"tiltlog: internal error: {type(exc).__name__}: {exc} (set TILTLOG_DEBUG=1 for the traceback)",
                err=True,
            )
            ctx.exit(3)


def warn(message: str) -> None:
    """Print one warning line on stderr."""
    click.echo(f"tiltlog: warning: {message}", err=True)


def log_options(func):
    """The channel-spec options every command that reads a log takes."""

    @click.option(
        "--map",
        "map_items",
        multiple=True,
        metavar="CHANNEL=SOURCE",
        help="Where a channel comes from: a CSV column or an MCAP TOPIC.FIELD.PATH "
        "(e.g. gyro=/imu/data.angular_velocity.y). CHANNEL: time, tilt, gyro, encoder. Repeatable.",
    )
    @click.option(
        "--unit",
        "unit_items",
        multiple=True,
        metavar="CHANNEL=UNIT",
        help="Unit of a channel in the file: deg, rad, deg/s, rad/s, s, ms, us, ns; "
        "a leading '-' flips the sign (gyro=-rad/s). Repeatable.",
    )
    @click.option("--rate", "rate_hz", type=float, default=None, help="Base rate in Hz (default: the gyro's rate).")
    @click.option(
        "--time-source",
        type=click.Choice(["header", "log", "publish"]),
        default=None,
        help="MCAP timestamps: header.stamp (default when present), log time or publish time.",
    )
    @functools.wraps(func)
    def wrapper(*args, map_items, unit_items, rate_hz, time_source, **kwargs):
        from tiltlog.io.spec import parse_spec

        spec = parse_spec(map_items, unit_items)
        kwargs["load"] = functools.partial(_load, spec=spec, rate_hz=rate_hz, time_source=time_source)
        return func(*args, **kwargs)

    return wrapper


def _load(path: str, *, spec, rate_hz, time_source, quiet: bool = False):
    from tiltlog.io import load_log

    log = load_log(path, spec, rate_hz=rate_hz, time_source=time_source)
    if not quiet:
        for w in log.warnings:
            warn(f"{path}: {w}")
    return log


def _print_json(obj) -> None:
    click.echo(json.dumps(obj, indent=2, allow_nan=False, default=_json_default))


def _json_default(o):
    import numpy as np

    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="tiltlog")
def cli() -> None:
    """tiltlog: delay, bandwidth and delay-compensating fusion for MEMS tilt-sensor logs.

    Reads CSV or MCAP (JSON / ROS 2) logs of a tilt sensor, a gyro and (optionally) an encoder.
    """


@cli.command()
@click.argument("log_path", metavar="LOG", type=click.Path(dir_okay=False))
@log_options
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
def info(log_path: str, as_json: bool, load) -> None:
    """What is in LOG: channels, sources, units, rates, gaps, held samples, saturation, warnings."""
    from tiltlog.report.info import format_summary, log_summary

    log = load(log_path, quiet=True)  # warnings are part of the summary
    summary = log_summary(log)
    if as_json:
        for w in log.warnings:
            warn(f"{log_path}: {w}")
        _print_json(summary)
    else:
        click.echo(format_summary(summary))


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point."""
    cli.main(args=argv, prog_name="tiltlog")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
