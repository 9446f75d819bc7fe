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

from tiltlog.cli_options import MAX_RATE_HZ, NONNEGATIVE, POSITIVE, POSITIVE_OR_INF, Number, check_against_log
from tiltlog.defaults import (A1_DEG2, BETA_RAD_S, DEFAULT_SKIP_S, GYRO_NOISE_DENSITY_DPS_RTHZ,
                              GYRO_RATE_RANDOM_WALK_DPS_RTS)
from tiltlog.errors import TiltlogError
from tiltlog.messages import clean_message, name_once
from tiltlog.methods import METHODS, REGISTRY

__all__ = ["main", "cli"]


class _Group(click.Group):
    """A click group that turns a TiltlogError into one line on stderr and exit status 2.

    So do usage errors (a bad option value names the option), unreadable or unwritable files
    (``OSError``) and running out of memory (``--rate`` too high for the log): none of these is a bug.
    """

    def invoke(self, ctx: click.Context):
        _STATE.reset()
        try:
            return super().invoke(ctx)
        except TiltlogError as exc:
            click.echo(f"tiltlog: error: {_error_text(str(exc))}", err=True)
            ctx.exit(2)
        except click.UsageError as exc:
            where = exc.ctx.command_path if exc.ctx is not None else "tiltlog"
            click.echo(f"tiltlog: error: {clean_message(exc.format_message())} (see '{where} -h')", err=True)
            ctx.exit(2)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise
        except KeyboardInterrupt:
            click.echo("tiltlog: interrupted", err=True)
            ctx.exit(130)
        except OSError as exc:  # a file that cannot be read or written after the checks (disk full, vanished)
            what = f"{exc.filename}: " if exc.filename else ""
            click.echo(f"tiltlog: error: {what}{(exc.strerror or str(exc)).lower()}", err=True)
            ctx.exit(2)
        except MemoryError:
            click.echo("tiltlog: error: out of memory (a --rate too high for the log's length?)", err=True)
            ctx.exit(2)
        except Exception as exc:  # a bug: still one line, traceback on request
            if os.environ.get("TILTLOG_DEBUG"):
                traceback.print_exc()
            click.echo(
                f"tiltlog: internal error: {type(exc).__name__}: {exc} (set TILTLOG_DEBUG=1 for the traceback)",
                err=True,
            )
            ctx.exit(3)


class _State:
    """Per-invocation message state: the file being worked on, the warnings already printed."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.current: str | None = None
        self.printed: set[str] = set()


_STATE = _State()


def _error_text(message: str) -> str:
    return name_once(_STATE.current, message)


def warn(message: str) -> None:
    """Print one warning line on stderr (each distinct warning once per command)."""
    text = clean_message(message)
    if text in _STATE.printed:
        return
    _STATE.printed.add(text)
    click.echo(f"tiltlog: warning: {text}", err=True)


def channel_options(func):
    """The channel-spec options (``--map``, ``--unit``, ``--rate``, ``--time-source``, ``--decimal``), passed raw
    as ``channels``."""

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
    @click.option("--rate", "rate_hz", type=Number(0.0, high=MAX_RATE_HZ), default=None,
                  help=f"Base rate in Hz, > 0 and <= {MAX_RATE_HZ:g} (default: the gyro's rate).")
    @click.option(
        "--time-source",
        type=click.Choice(["header", "log", "publish"]),
        default=None,
        help="MCAP timestamps: header.stamp (default when present), log time or publish time.",
    )
    @click.option("--decimal", type=click.Choice([".", ","]), default=None,
                  help="CSV decimal mark (default: detected; ',' needs ';' or tab separators).")
    @functools.wraps(func)
    def wrapper(*args, map_items, unit_items, rate_hz, time_source, decimal, **kwargs):
        kwargs["channels"] = {"map": list(map_items), "unit": list(unit_items), "rate_hz": rate_hz,
                              "time_source": time_source, "decimal": decimal}
        return func(*args, **kwargs)

    return wrapper


def log_options(func):
    """The channel-spec options every command that reads a log takes; the command gets ``load(path)``."""

    @channel_options
    @functools.wraps(func)
    def wrapper(*args, channels, **kwargs):
        from tiltlog.io.spec import parse_spec

        parse_spec(channels["map"], channels["unit"], channels.get("decimal"))  # a bad option fails before any file is read
        kwargs["load"] = functools.partial(_load, map_items=channels["map"], unit_items=channels["unit"],
                                           rate_hz=channels["rate_hz"], time_source=channels["time_source"],
                                           decimal=channels.get("decimal"))
        return func(*args, **kwargs)

    return wrapper


def _load(path: str, *, map_items, unit_items, rate_hz, time_source, decimal=None, quiet: bool = False,
          need=("tilt", "gyro"), optional=("encoder",)):
    """Read ``path``; a channel of ``need`` that carries no signal is an error, one of ``optional`` is left out
    with its warning (:func:`tiltlog.io.sanity.require_usable`; ``need=()``: no check, as ``info``)."""
    from tiltlog.api import load
    from tiltlog.io.sanity import channel_problems, require_usable

    _STATE.current = str(path)  # errors without a file name get this one
    log = load(path, map=list(map_items), unit=list(unit_items), rate=rate_hz, time_source=time_source,
               decimal=decimal)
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


def _outputs(inputs, *outputs) -> None:
    """Check every output of a command against its inputs before any work (see :mod:`tiltlog.io.outputs`)."""
    from tiltlog.io.outputs import check_outputs

    check_outputs(inputs, [o for o in outputs if o is not None and o.path is not None])


def _out(path, option="-o", **kw):
    from tiltlog.io.outputs import Output

    return None if path is None else Output(str(path), option, **kw)


def _print_json(obj) -> None:
    click.echo(json.dumps(obj, indent=2, allow_nan=False, default=_json_default))


def _json_default(o):
    import numpy as np

    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _choices(names) -> str:
    """``a, b or c``: the methods a help text lists (from the registry)."""
    names = list(names)
    return ", ".join(names[:-1]) + " or " + names[-1]


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="tiltlog")
def cli() -> None:
    """tiltlog: delay, bandwidth and delay-compensating fusion for MEMS tilt-sensor logs.

    Reads CSV or MCAP (JSON / ROS 2) logs of a tilt sensor, a gyro and (optionally) an encoder.
    """


@cli.command()
@click.argument("log_path", metavar="LOG", type=click.Path())
@log_options
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@click.option("--all", "list_all", is_flag=True,
              help="Also list every topic and numeric field (or CSV column) with its rate, count and range.")
def info(log_path: str, as_json: bool, list_all: bool, load) -> None:
    """What is in LOG: channels, sources, units, rates, gaps, held samples, saturation, warnings."""
    from tiltlog.render.info_text import format_listing, format_summary, listing_dicts, log_summary

    listing = None
    if list_all:
        from tiltlog.io.inventory import list_log

        from tiltlog.io.spec import parse_spec

        kw = getattr(load, "keywords", {})
        listing = list_log(log_path, parse_spec(kw.get("map_items", ()), kw.get("unit_items", ()), kw.get("decimal")))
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
        _print_json(summary)
    else:
        click.echo(format_summary(summary) + ("" if listing is None else "\n" + format_listing(listing)))


def _progress(message: str) -> None:
    click.echo(f"tiltlog: {message}", err=True)


def _read_paramset(path: str | None):
    if path is None:
        return None
    from tiltlog.io.params_file import read_params
    from tiltlog.paramset import ParamSet

    return ParamSet.from_tables(read_params(path), source=path)


# ---------------------------------------------------------------------------------------------- identify
@cli.command()
@click.argument("log_paths", metavar="LOG...", nargs=-1, required=True, type=click.Path())
@log_options
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@click.option("-o", "--output", "params_out", type=click.Path(dir_okay=False), default=None,
              help="Write the [identified] table of a params.toml that fuse / tune / report read.")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False), default=None,
              help="Write a Bode figure (measured response, coherence, fitted model, -3 dB point) as PNG.")
def identify(log_paths: tuple[str, ...], as_json: bool, params_out: str | None, plot_path: str | None,
             load) -> None:
    """The tilt sensor's delay N and bandwidth (Bode fit of lag + pure delay), and gyro sanity.

    The pure delay is the model's delay term; the group delay at low frequency adds the lag's own
    group delay (what a plain cross-correlation sees). Without an encoder the delay is found
    against the gyro-integrated angle. Several logs of one rig (each with an encoder) get one
    sensor model fitted to all of them.
    """
    from tiltlog import api
    from tiltlog.render.identify_text import format_identification

    _outputs(list(log_paths), _out(params_out), _out(plot_path, "--plot"))
    logs = [load(p) for p in log_paths]
    log_path = ", ".join(log_paths)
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
        warn(name_once(log_path, w))
    if as_json:
        _print_json(d)
    else:
        click.echo(format_identification(d, log_path))
        if params_out:
            click.echo(f"wrote {params_out}")
        if plot_path:
            click.echo(f"wrote {plot_path}")


# ---------------------------------------------------------------------------------------------- fuse
def _delay_option(value: str | None):
    if value is None or value == "auto":
        return value
    try:
        n = int(value)
    except ValueError:
        raise click.BadParameter(f"must be a whole number of samples >= 0 or 'auto', not {value!r}",
                                 param_hint="--delay") from None
    if n < 0:
        raise click.BadParameter(f"must be >= 0, not {n}", param_hint="--delay")
    return n


@cli.command()
@click.argument("log_path", metavar="LOG", type=click.Path())
@log_options
@click.option("--method", "method", default=None,
              help=f"{_choices(METHODS)}. Default: the params file's 'recommended', else paper.")
@click.option("--beta", "beta_rad_s", type=POSITIVE, default=None,
              help=f"Complementary-filter crossover in rad/s (default {BETA_RAD_S:g}, the paper's).")
@click.option("--A1", "A1_deg2", type=POSITIVE, default=None,
              help=f"Tilt measurement variance at update instants, deg^2 (default {A1_DEG2:g}).")
@click.option("--A2", "A2_deg2", type=POSITIVE_OR_INF, default=None,
              help="mkf measurement variance between updates, deg^2 (default inf: M = F^(N-1), eq. 33).")
@click.option("--q-angle", "q_angle_deg2", type=NONNEGATIVE, default=None,
              help=f"Process-noise variance of the angle per sample, deg^2 (default: ({GYRO_NOISE_DENSITY_DPS_RTHZ:g} deg/s/sqrt(Hz))^2 x Ts, a gyro's white noise over one sample).")
@click.option("--q-bias", "q_bias_dps2", type=NONNEGATIVE, default=None,
              help=f"Process-noise variance of the bias per sample, (deg/s)^2 (default: ({GYRO_RATE_RANDOM_WALK_DPS_RTS:g} deg/s/sqrt(s))^2 x Ts, a rate random walk over one sample).")
@click.option("--gyro-lag", "gyro_lag_s", type=NONNEGATIVE, default=None,
              help="Gyro low-pass time constant to compensate, s (default: the identified one for model, 0 otherwise).")
@click.option("--gyro-range", "gyro_range_dps", type=POSITIVE_OR_INF, default=None,
              help="Gyro clipping level, deg/s: peaks on the rail are rebuilt (default: the identified saturation "
                   "for model, none (inf) otherwise).")
@click.option("--gyro-scale", "gyro_scale", type=POSITIVE, default=None,
              help="The gyro reads this times the true rate; the rate is divided by it (default: for model the "
                   "identified scale when 1 lies outside its 90 % interval, 1 otherwise).")
@click.option("--delay", "delay", default="auto", show_default=True,
              help="Delay N in samples, or 'auto' = the identified group delay (pure delay + lag) of the tilt sensor.")
@click.option("--params", "params_path", type=click.Path(dir_okay=False), default=None,
              help="params.toml from identify / tune; flags override it.")
@click.option("-o", "--output", "out_path", type=click.Path(dir_okay=False), default=None,
              help="Write the estimate on the source's clock: .csv (the source's time column, theta_deg, "
                   "bias_dps, gyro_corrected_dps where the method has them) or .mcap (topic /tiltlog/METHOD, JSON).")
@click.option("--ros2", is_flag=True,
              help="MCAP output as ROS 2 std_msgs/msg/Float64 topics /tiltlog/METHOD/angle|bias|gyro_corrected "
                   "in rad and rad/s (REP 103).")
@click.option("--append", "append", is_flag=True,
              help="MCAP output: a copy of the source MCAP with the estimate topics added (the source is untouched).")
@click.option("--skip", "skip_s", type=NONNEGATIVE, default=DEFAULT_SKIP_S, show_default=True,
              help="Seconds of warm-up left out of the error figures.")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary (method, parameters, errors).")
@click.option("--inputs", "with_inputs", is_flag=True,
              help="With -o: also write the filter's exact inputs on the base-rate grid (gyro_dps, tilt_deg, tilt_new), "
                   "to replay in a firmware test bench against `tiltlog export`.")
def fuse(log_path, method, beta_rad_s, A1_deg2, A2_deg2, q_angle_deg2, q_bias_dps2, gyro_lag_s, gyro_range_dps, gyro_scale,
         delay,
         params_path, out_path, ros2, append, skip_s, as_json, with_inputs, load) -> None:
    """Replay one fusion filter on LOG, causally, as it would have run live.

    \b
    tilt     the raw tilt sensor (the paper's "before")
    gyro     integrated gyro, started from the tilt sensor (drifts)
    cf       complementary filter, eq. 34-35 (gyro delayed by N; output still delayed)
    kf       standard Kalman filter ignoring the delay
    mkf      the paper's modified Kalman filter (eq. 30-33) on the raw tilt
    paper    the paper's scheme (Fig. 9): cf pre-filter + mkf post-filter
    horizon  delayed-horizon Kalman filter fusing every tilt sample + output predictor
    model    Kalman filter with the identified sensor lag and delay in its state
    """
    from tiltlog import api

    delay = _delay_option(delay)
    if with_inputs and not out_path:
        raise click.UsageError("--inputs needs -o FILE")
    if method is not None:
        if method not in METHODS:
            raise click.BadParameter(f"unknown method {method!r}; choose from {', '.join(METHODS)}",
                                     param_hint="--method")
    if with_inputs and ros2:
        raise click.BadParameter("--inputs writes CSV or JSON MCAP columns, not ROS 2 topics", param_hint="--inputs")
    if (ros2 or append) and not (out_path and out_path.lower().endswith(".mcap")):
        raise click.BadParameter("--ros2 and --append need -o FILE.mcap", param_hint="--ros2/--append")
    if append:
        from tiltlog.io.mcap import is_mcap

        if not is_mcap(log_path):
            raise click.BadParameter("--append copies the source MCAP; LOG is not an MCAP", param_hint="--append")
    _outputs([log_path, params_path], _out(out_path))
    paramset = _read_paramset(params_path)
    log = load(log_path)
    check_against_log(log, log_path, delay=delay, skip_s=skip_s, gyro_lag_s=gyro_lag_s)
    overrides = {"beta_rad_s": beta_rad_s, "A1_deg2": A1_deg2, "A2_deg2": A2_deg2,
                 "q_angle_deg2": q_angle_deg2, "q_bias_dps2": q_bias_dps2, "gyro_lag_s": gyro_lag_s,
                 "gyro_range_dps": gyro_range_dps, "gyro_scale": gyro_scale,
                 "delay_samples": None if delay == "auto" else delay}
    result = api.fuse(log, method, paramset, skip_s=skip_s, **overrides)
    for w in result.warnings:
        warn(name_once(log_path, w))
    if out_path:
        from tiltlog.io.estimates import csv_time_column, write_estimate_file

        est = result.result.estimate
        inputs = {"gyro_dps": log.gyro_dps, "tilt_deg": log.tilt_deg, "tilt_new": log.tilt_new} if with_inputs else None
        write_estimate_file(out_path, est.method, est.t_s, est.quantities(), t0_ns=log.t0_ns, ros2=ros2,
                            append_to=log_path if append else None, time_column=csv_time_column(log.time_source),
                            inputs=inputs)
    summary = result.to_dict(log_path)
    if as_json:
        _print_json(summary)
    else:
        click.echo(result.format(log_path))
        if out_path:
            click.echo(f"wrote {out_path}")


# ---------------------------------------------------------------------------------------------- report
def _methods_option(text: str | None):
    if text is None:
        return METHODS
    names = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in names if m not in METHODS]
    if bad or not names:
        raise click.BadParameter(f"unknown method(s) {bad}; choose from {', '.join(METHODS)}", param_hint="--methods")
    # tilt and gyro are the "before" references every table and figure needs.
    return tuple(dict.fromkeys(["tilt", "gyro", *names]))


def _print_schema(ctx, _param, value) -> None:
    if not value or ctx.resilient_parsing:
        return
    from tiltlog.render.schema import schema_text

    click.echo(schema_text(), nl=False)
    ctx.exit(0)


@cli.command()
@click.argument("log_paths", metavar="LOG...", nargs=-1, required=True, type=click.Path())
@log_options
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Directory for report.md, metrics.json and the PNG figures.")
@click.option("--params", "params_path", type=click.Path(dir_okay=False), default=None,
              help="params.toml from identify / tune (default: identify each log, default parameters).")
@click.option("--methods", "methods", default=None, help="Comma-separated methods (default: all).")
@click.option("--skip", "skip_s", type=NONNEGATIVE, default=DEFAULT_SKIP_S, show_default=True,
              help="Seconds of filter warm-up left out of every error figure.")
@click.option("--format", "fmt", type=click.Choice(["png", "svg", "pdf"]), default="png", show_default=True,
              help="Figure file format.")
@click.option("--schema", "schema", is_flag=True, is_eager=True, expose_value=False, callback=_print_schema,
              help="Print the JSON Schema of metrics.json and exit.")
def report(log_paths, out_dir, params_path, methods, skip_s, fmt, load) -> None:
    """Identify each LOG, run every method, write report.md + metrics.json + figures into DIR.

    The error tables have the form of the paper's Tables II-IV (RMS and max error against the
    encoder, before = raw tilt, after = each method), with the bandwidth before and after.
    """
    from tiltlog.render.write import report_members
    from tiltlog.commands.report import run_report

    _outputs([*log_paths, params_path], _out(out_dir, is_dir=True, members=report_members(out_dir, log_paths)))
    methods = _methods_option(methods)
    paramset = _read_paramset(params_path)
    metrics = run_report(log_paths, functools.partial(load, quiet=True), out_dir, paramset=paramset, methods=methods,
                         skip_s=skip_s, progress=_progress, warn=warn, fmt=fmt)
    for entry in metrics["logs"]:
        rec = entry["recommended"]
        m = entry["methods"].get(rec, {})
        before = entry["methods"].get("tilt", {})
        if not rec:
            click.echo(f"{entry['log']}: nothing recommended: {entry['recommended_reason']}")
        elif m.get("rms_deg") is not None and before.get("rms_deg") is not None:
            click.echo(f"{entry['log']}: recommended {rec}: RMS {before['rms_deg']:.2f} -> {m['rms_deg']:.2f} deg, "
                       f"max {before['max_deg']:.2f} -> {m['max_deg']:.2f} deg")
        else:
            click.echo(f"{entry['log']}: recommended {rec} (no encoder: errors unavailable)")
    click.echo(f"wrote {os.path.join(out_dir, 'report.md')}")
    failed = metrics.get("failed", [])
    if failed:
        raise TiltlogError(f"{len(failed)} of {len(log_paths)} logs could not be reported ("
                           + ", ".join(f["log"] for f in failed) + "); their errors are in report.md")


# ---------------------------------------------------------------------------------------------- check
@cli.command()
@click.argument("log_paths", metavar="[LOG...]", nargs=-1, type=click.Path())
@click.option("--expected", "expected_path", required=True, type=click.Path(dir_okay=False),
              help="Golden metrics (e.g. sample_logs/expected.json).")
@click.option("--update", is_flag=True, help="Rewrite the expected file with the fresh metrics (deliberately); "
              "refused when a log's channels fail the sanity checks.")
@channel_options
def check(log_paths, expected_path, update, channels) -> None:
    """Re-run the analysis of the logs in --expected (or LOG...) and fail (exit 1) on any regression.

    Gates each log's error metrics (RMS / max) and its identification (pure and group delay,
    bandwidth, model family). Each log is read with the channel options recorded for it; --map /
    --unit / --rate / --time-source given here apply to the LOGs named and are recorded by --update.
    """
    from tiltlog.commands.check import run_check

    outcome = run_check(expected_path, log_paths, update=update, channels=channels, progress=_progress)
    for line in outcome.lines:
        click.echo(line)
    if not outcome.ok:
        raise SystemExit(1)


# ---------------------------------------------------------------------------------------------- tune
@cli.command()
@click.argument("log_paths", metavar="LOG...", nargs=-1, required=True, type=click.Path())
@log_options
@click.option("--methods", "methods", default=None,
              help=f"Comma-separated methods to tune (default: {', '.join(m for m in METHODS if REGISTRY[m].searched)}).")
@click.option("--validate", "validate_paths", multiple=True, type=click.Path(),
              help="Another log of the same rig to measure the tuned parameters on (held out). Repeatable.")
@click.option("--params", "params_path", type=click.Path(dir_okay=False), default=None,
              help="Take [identified] from this params.toml instead of identifying the logs.")
@click.option("-o", "--output", "out_path", required=True, type=click.Path(dir_okay=False),
              help="params.toml to write ([identified], one table per method, recommended).")
@click.option("--skip", "skip_s", type=NONNEGATIVE, default=DEFAULT_SKIP_S, show_default=True,
              help="Seconds of warm-up left out of the errors.")
@click.option("--json", "as_json", is_flag=True, help="Print the tuning table as JSON.")
def tune(log_paths, methods, validate_paths, params_path, out_path, skip_s, as_json, load) -> None:
    """Tune each method's parameters on LOG... against the encoder, judged by held-out error.

    One log: fitted on alternate time blocks, judged on the others; several logs of one rig: their
    mean error, judged leave-one-log-out. The starting values are kept when the search does not
    hold out; parameters that end on their search bound are flagged.
    """
    from tiltlog import api
    from tiltlog.io.params_file import write_params

    names = None if methods is None else tuple(m.strip() for m in methods.split(",") if m.strip())
    if names is not None:
        if not names or not set(names) <= set(METHODS):
            raise click.BadParameter(f"methods are {', '.join(METHODS)}; got {', '.join(names) or 'none'}",
                                     param_hint="--methods")
    _outputs([*log_paths, params_path, *validate_paths], _out(out_path))
    paramset = _read_paramset(params_path)
    logs = []
    for p in log_paths:
        log = load(p, need=("tilt", "gyro", "encoder"), optional=())  # the errors are measured against it
        check_against_log(log, p, skip_s=skip_s)
        if log.encoder_deg is None:
            raise TiltlogError(f"{p}: tuning needs an encoder in the log to measure errors against")
        logs.append(log)
    validate = [load(p, need=("tilt", "gyro", "encoder"), optional=()) for p in validate_paths]
    _STATE.current = log_paths[0]
    found = api.tune(logs, paramset, methods=names, validate=validate, skip_s=skip_s, progress=_progress)
    found = type(found)(found.result, ", ".join(log_paths), tuple(validate_paths))  # labels as the user typed them
    write_params(out_path, found.paramset().to_tables())
    if as_json:
        _print_json(found.to_dict())
    else:
        click.echo(found.format())
        click.echo(f"wrote {out_path}")


# ---------------------------------------------------------------------------------------------- export
@cli.command("export")
@click.option("--params", "params_path", required=True, type=click.Path(dir_okay=False),
              help="params.toml from identify / tune (its [identified] sample_rate_hz is baked in).")
@click.option("--method", "method", default=None,
              help=f"{_choices(m for m in METHODS if REGISTRY[m].exportable)}. Default: the params file's 'recommended', "
                   "else paper.")
@click.option("--float", "single", is_flag=True, help="Every type float (an MCU without a double FPU).")
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Directory for tiltlog_filter.h and tiltlog_filter.c.")
def export(params_path, method, single, out_dir) -> None:
    """The tuned filter as plain C99 for the microcontroller: tiltlog_filter.h / .c.

    No heap, nothing of libc beyond <math.h>; the constants baked in, with where each came from.
    Call tiltlog_filter_step once per base-rate sample; it equals `tiltlog fuse` on the same samples.
    """
    from tiltlog.export import export_filter, write_export

    _outputs([params_path], _out(out_dir, is_dir=True, members=("tiltlog_filter.h", "tiltlog_filter.c")))
    exported = export_filter(_read_paramset(params_path), method, single=single)
    paths = write_export(exported, out_dir)
    click.echo(f"exported {exported.method} ({exported.real}, {exported.sample_rate_hz:g} Hz): state "
               f"{exported.state_bytes} bytes, about {exported.ops_per_step} floating-point operations per step")
    for note in exported.ops_notes:
        click.echo(f"  {note}")
    for path in paths:
        click.echo(f"wrote {path}")


# ---------------------------------------------------------------------------------------------- simulate
def _simulate_options(func):
    import dataclasses

    # config only (not the simulator package): keeps `import tiltlog.cli` light.
    from tiltlog.simulate.config import TILT_FILTERS, RigConfig

    for f in reversed([f for f in dataclasses.fields(RigConfig) if f.name != "profile"]):
        default = f.default
        typ = {"int": int, "float": float, "str": str}.get(type(default).__name__, float)
        if f.name == "tilt_filter":
            typ = click.Choice(TILT_FILTERS)
        func = click.option(
            "--" + f.name.replace("_", "-"), f.name, type=typ, default=None,
            help=f"RigConfig.{f.name} (default {default!r}; see tiltlog.simulate.RigConfig).",
        )(func)
    return func


@cli.command()
@click.argument("profile", type=click.Choice(["one-direction", "swing", "fast"]))
@click.option("-o", "--output", "out_path", required=True, type=click.Path(dir_okay=False),
              help="Output log: .csv or .mcap (JSON messages; with --ros2, ROS 2 CDR topics).")
@click.option("--ros2", is_flag=True, help="Write ROS 2 CDR (sensor_msgs/Imu, JointState, std_msgs/Float64).")
@_simulate_options
def simulate(profile, out_path, ros2, **options) -> None:
    """Simulate the paper's bench (CMPS10-like tilt sensor, MLX90609-like gyro, encoder) into a log.

    PROFILE is one of the paper's experiments: one-direction (Table II), swing (Table III),
    fast (Table IV). The true angle is written too (channel truth). Every RigConfig field is an
    option (e.g. --tilt-delay-s 0.2 --tilt-filter first_order --tilt-bandwidth-hz 0.3).
    """
    from tiltlog.simulate import RigConfig, simulate as run_simulate

    if out_path.lower().endswith(".csv"):
        fmt = "csv"
        if ros2:
            raise click.BadParameter("--ros2 needs an .mcap output", param_hint="--ros2")
    elif out_path.lower().endswith(".mcap"):
        fmt = "ros2" if ros2 else "mcap"
    else:
        raise click.BadParameter("the output must end in .csv or .mcap", param_hint="-o")
    _outputs([], _out(out_path))
    config = RigConfig(profile=profile, **{k: v for k, v in options.items() if v is not None})
    rec = run_simulate(config)
    rec.write(out_path, fmt)
    n = {k: len(c.t_s) for k, c in rec.channels.items()}
    click.echo(f"wrote {out_path} ({fmt}): {config.duration_s:g} s, " + ", ".join(f"{k} {v}" for k, v in n.items()))


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point."""
    cli.main(args=argv, prog_name="tiltlog")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
