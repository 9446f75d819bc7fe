"""The ``tiltlog`` command line: click definitions only (options, help, exit status); each command calls
its end-to-end function in :mod:`tiltlog.commands` (``tiltlog.commands.fuse.fuse_command``, ...).

Exit status: 0 success, 1 ``check`` found a regression, 2 a :class:`~tiltlog.errors.TiltlogError`
(bad input, bad option; one line on stderr), 3 an internal error (a bug: one line on stderr,
the traceback with ``TILTLOG_DEBUG=1``).
"""

from __future__ import annotations

import os
import sys
import traceback

import click

from tiltlog.cli_options import (MAX_RATE_HZ, NONNEGATIVE, Number, channel_options, choices,
                                 filter_option, log_options, parse_delay, parse_report_methods, parse_tune_methods,
                                 simulate_options)
from tiltlog.commands.session import SESSION, error_text
from tiltlog.defaults import (A1_DEG2, BETA_RAD_S, DEFAULT_SKIP_S, GYRO_NOISE_DENSITY_DPS_RTHZ,
                              GYRO_RATE_RANDOM_WALK_DPS_RTS)
from tiltlog import __version__
from tiltlog.errors import TiltlogError
from tiltlog.messages import clean_message
from tiltlog.methods import METHODS, REGISTRY

__all__ = ["main", "cli"]


class _Group(click.Group):
    """A click group that turns a TiltlogError into one line on stderr and exit status 2.

    So do usage errors (a bad option value names the option), unreadable or unwritable files
    (``OSError``) and running out of memory (``--rate`` too high for the log): none of these is a bug.
    """

    def invoke(self, ctx: click.Context):
        SESSION.reset()
        try:
            return super().invoke(ctx)
        except TiltlogError as exc:
            click.echo(f"tiltlog: error: {error_text(str(exc))}", err=True)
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


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(version=__version__, prog_name="tiltlog")  # works from a source tree too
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
    from tiltlog.commands.info import info_command

    info_command(log_path, load, as_json=as_json, list_all=list_all)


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
    from tiltlog.commands.identify import identify_command

    identify_command(log_paths, load, as_json=as_json, params_out=params_out, plot_path=plot_path)


_FUSE_HELP = ("Replay one fusion filter on LOG, causally, as it would have run live.\n\n\b\n"
              + "\n".join(f"{m.name:8s} {m.title}" for m in REGISTRY.values()))


@cli.command(help=_FUSE_HELP)
@click.argument("log_path", metavar="LOG", type=click.Path())
@log_options
@click.option("--method", "method", default=None,
              help=f"{choices(METHODS)}. Default: the params file's 'recommended', else paper.")
@click.option("--beta", "beta_rad_s", type=filter_option("beta_rad_s"), default=None,
              help=f"Complementary-filter crossover in rad/s (default {BETA_RAD_S:g}, the paper's).")
@click.option("--A1", "A1_deg2", type=filter_option("A1_deg2"), default=None,
              help=f"Tilt measurement variance at update instants, deg^2 (default {A1_DEG2:g}).")
@click.option("--A2", "A2_deg2", type=filter_option("A2_deg2"), default=None,
              help="mkf measurement variance between updates, deg^2 (default inf: M = F^(N-1), eq. 33).")
@click.option("--q-angle", "q_angle_deg2", type=filter_option("q_angle_deg2"), default=None,
              help=f"Process-noise variance of the angle per sample, deg^2 (default: ({GYRO_NOISE_DENSITY_DPS_RTHZ:g} deg/s/sqrt(Hz))^2 x Ts, a gyro's white noise over one sample).")
@click.option("--q-bias", "q_bias_dps2", type=filter_option("q_bias_dps2"), default=None,
              help=f"Process-noise variance of the bias per sample, (deg/s)^2 (default: ({GYRO_RATE_RANDOM_WALK_DPS_RTS:g} deg/s/sqrt(s))^2 x Ts, a rate random walk over one sample).")
@click.option("--gyro-lag", "gyro_lag_s", type=filter_option("gyro_lag_s"), default=None,
              help="Gyro low-pass time constant to compensate, s (default: the identified one for model, 0 otherwise).")
@click.option("--gyro-range", "gyro_range_dps", type=filter_option("gyro_range_dps"), default=None,
              help="Gyro clipping level, deg/s: peaks on the rail are rebuilt (default: the identified saturation "
                   "for model, none (inf) otherwise).")
@click.option("--gyro-scale", "gyro_scale", type=filter_option("gyro_scale"), default=None,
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
              help="MCAP output as ROS 2: sensor_msgs/msg/JointState /tiltlog/METHOD/joint_state (header stamp = the "
                   "source sample's time; position = angle in rad, velocity = corrected rate in rad/s) and "
                   "std_msgs/msg/Float64 topics /tiltlog/METHOD/angle|bias|gyro_corrected (REP 103 units).")
@click.option("--append", "append", is_flag=True,
              help="A copy of the source with the estimate topics added (the source is untouched): -o FILE.mcap "
                   "from an MCAP file; from a rosbag2 directory (sqlite3 or MCAP) -o NEW_DIR, a new bag "
                   "directory with its metadata.yaml (needs --ros2).")
@click.option("--skip", "skip_s", type=NONNEGATIVE, default=DEFAULT_SKIP_S, show_default=True,
              help="Seconds of warm-up left out of the error figures.")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary (method, parameters, errors).")
@click.option("--inputs", "with_inputs", is_flag=True,
              help="With -o: also write the filter's exact inputs on the base-rate grid (gyro_dps, tilt_deg, tilt_new), "
                   "to replay in a firmware test bench against `tiltlog export`.")
@click.option("--force", "force", is_flag=True,
              help="Run and write the estimate even when the gyro's sign or unit check fails (else: exit 2, naming the fix).")
def fuse(log_path, method, beta_rad_s, A1_deg2, A2_deg2, q_angle_deg2, q_bias_dps2, gyro_lag_s, gyro_range_dps,
         gyro_scale, delay, params_path, out_path, ros2, append, skip_s, as_json, with_inputs, force, load) -> None:
    from tiltlog.commands.fuse import fuse_command

    overrides = {"beta_rad_s": beta_rad_s, "A1_deg2": A1_deg2, "A2_deg2": A2_deg2,
                 "q_angle_deg2": q_angle_deg2, "q_bias_dps2": q_bias_dps2, "gyro_lag_s": gyro_lag_s,
                 "gyro_range_dps": gyro_range_dps, "gyro_scale": gyro_scale}
    fuse_command(log_path, load, method=method, params_path=params_path, out_path=out_path, ros2=ros2, append=append,
                 with_inputs=with_inputs, as_json=as_json, skip_s=skip_s, delay=parse_delay(delay), overrides=overrides,
                 force=force)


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
@click.option("--html/--no-html", "html", default=True, show_default=True,
              help="Also write report.html: the whole report as one self-contained page (opens offline) whose "
                   "time series zoom and pan over the whole log, down to every sample.")
@click.option("--schema", "schema", is_flag=True, is_eager=True, expose_value=False, callback=_print_schema,
              help="Print the JSON Schema of metrics.json and exit.")
def report(log_paths, out_dir, params_path, methods, skip_s, fmt, html, load) -> None:
    """Identify each LOG, run every method, write report.md, report.html, metrics.json + figures into DIR.

    The error tables have the form of the paper's Tables II-IV (RMS and max error against the
    encoder, before = raw tilt, after = each method), with the bandwidth before and after.
    """
    from tiltlog.commands.report import report_command

    report_command(log_paths, load, out_dir, params_path=params_path, methods=parse_report_methods(methods),
                   skip_s=skip_s, fmt=fmt, html=html)


@cli.command()
@click.argument("log_items", metavar="LOG_OR_GLOB...", nargs=-1, required=True)
@log_options
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Directory for survey.md, survey.csv / .parquet / .json, survey.png and the resumable "
              "survey.jsonl.")
@click.option("--params", "params_path", type=click.Path(dir_okay=False), default=None,
              help="params.toml every log is analysed with (default: identify each log, default parameters).")
@click.option("--methods", "methods", default=None, help="Comma-separated methods (default: all).")
@click.option("--skip", "skip_s", type=NONNEGATIVE, default=DEFAULT_SKIP_S, show_default=True,
              help="Seconds of filter warm-up left out of every error figure.")
@click.option("--jobs", "jobs", type=click.IntRange(min=1), default=None,
              help="Logs analysed at once on this machine (default: every usable CPU).")
@click.option("--scheduler", "scheduler", default=None, metavar="ADDRESS",
              help="Run on a dask.distributed cluster (e.g. tcp://10.0.0.5:8786) instead of local workers; "
              "needs pip install 'tiltlog[dask]'.")
def survey(log_items, out_dir, params_path, methods, skip_s, jobs, scheduler, load) -> None:
    """Many logs of one kind of rig (a bench's units, a fleet's bags): one row per log, the population's
    spread and the units out of family.

    Each row: pure and group delay, bandwidth and model family with their 90 % intervals, gyro bias,
    scale and rail, tilt noise, the recommended method's RMS / max, the findings. A log that cannot be
    read is a row with its error. Every CPU by default; a survey stopped halfway and run again redoes only
    the logs it had not finished (results keyed by each log's content and the options).
    """
    from tiltlog.commands.survey import survey_command

    survey_command(log_items, load, out_dir, params_path=params_path, methods=parse_report_methods(methods),
                   skip_s=skip_s, jobs=jobs, scheduler=scheduler)


@cli.command()
@click.argument("log_paths", metavar="[LOG...]", nargs=-1, type=click.Path())
@click.option("--expected", "expected_path", required=True, type=click.Path(dir_okay=False),
              help="Golden metrics (e.g. sample_logs/expected.json).")
@click.option("--update", is_flag=True, help="Rewrite the expected file with the fresh metrics (deliberately); "
              "refused when a log's channels fail the sanity checks.")
@click.option("--jobs", "jobs", type=click.IntRange(min=1), default=1, show_default=True,
              help="Logs analysed at once on local worker processes.")
@click.option("--scheduler", "scheduler", default=None, metavar="ADDRESS",
              help="Analyse the logs on a dask.distributed cluster (e.g. tcp://10.0.0.5:8786); "
              "needs pip install 'tiltlog[dask]'.")
@channel_options
def check(log_paths, expected_path, update, jobs, scheduler, channels) -> None:
    """Re-run the analysis of the logs in --expected (or LOG...) and fail (exit 1) on any regression.

    Gates each log's error metrics (RMS / max) and its identification (pure and group delay,
    bandwidth, model family). Each log is read with the channel options recorded for it; --map /
    --unit / --rate / --time-source given here apply to the LOGs named and are recorded by --update.
    """
    from tiltlog.commands.check import check_command

    check_command(expected_path, log_paths, update=update, channels=channels, jobs=jobs, scheduler=scheduler)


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
    from tiltlog.commands.tune import tune_command

    tune_command(log_paths, load, out_path, methods=parse_tune_methods(methods), validate_paths=validate_paths,
                 params_path=params_path, skip_s=skip_s, as_json=as_json)


@cli.command("export")
@click.option("--params", "params_path", required=True, type=click.Path(dir_okay=False),
              help="params.toml from identify / tune.")
@click.option("--method", "method", default=None,
              help=f"{choices(m for m in METHODS if REGISTRY[m].exportable)}. Default: the params file's "
                   "'recommended', else paper.")
@click.option("--float", "single", is_flag=True, help="Every type float (an MCU without a double FPU).")
@click.option("--rate", "rate_hz", type=Number(0.0, high=MAX_RATE_HZ), default=None,
              help="The MCU loop's rate in Hz: the constants are computed for it (default: --log's rate, "
                   "else the params file's [identified] sample_rate_hz).")
@click.option("--gyro-range", "gyro_range_dps", type=filter_option("gyro_range_dps", finite=True), default=None,
              help="The gyro's datasheet rail in deg/s: the C rebuilds the peaks clipped on it.")
@click.option("--log", "log_path", type=click.Path(dir_okay=True), default=None,
              help="Take this log's evidence exactly as `fuse LOG --params` does (its rate, its gyro's rail, "
                   "the choice on its encoder): the C then equals `fuse` on it.")
@click.option("--map", "map_items", multiple=True, metavar="CHANNEL=SOURCE",
              help="Where --log's channels come from, as for fuse.")
@click.option("--unit", "unit_items", multiple=True, metavar="CHANNEL=UNIT", help="--log's units, as for fuse.")
@click.option("--prefix", "prefix", default="tiltlog", show_default=True,
              help="Prefix of the C symbols and files (PREFIX_filter.h, PREFIX_filter_step): two filters in one "
                   "firmware take two prefixes.")
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Directory for PREFIX_filter.h and PREFIX_filter.c.")
def export(params_path, method, single, rate_hz, gyro_range_dps, log_path, map_items, unit_items, prefix,
           out_dir) -> None:
    """The tuned filter as plain C99 for the microcontroller: PREFIX_filter.h / .c.

    No heap, nothing of libc beyond <math.h>, C++-safe; the constants baked in, with where each came
    from (default / identified / tuned / log / flag), no paths or dates (same inputs, same bytes).
    Call PREFIX_filter_step once per base-rate sample; with --log LOG it equals `tiltlog fuse LOG
    --params` on the same samples.
    """
    from tiltlog.commands.export import export_command
    from tiltlog.commands.session import Loader

    export_command(params_path, out_dir, method=method, single=single, rate_hz=rate_hz,
                   gyro_range_dps=gyro_range_dps, log_path=log_path,
                   load=Loader(tuple(map_items), tuple(unit_items)), prefix=prefix)


@cli.command()
@click.argument("profile", type=click.Choice(["one-direction", "swing", "fast"]))
@click.option("-o", "--output", "out_path", required=True, type=click.Path(dir_okay=False),
              help="Output log: .csv or .mcap (JSON messages; with --ros2, ROS 2 CDR topics).")
@click.option("--ros2", is_flag=True, help="Write ROS 2 CDR (sensor_msgs/Imu, JointState, std_msgs/Float64).")
@simulate_options
def simulate(profile, out_path, ros2, **options) -> None:
    """Simulate the paper's bench (CMPS10-like tilt sensor, MLX90609-like gyro, encoder) into a log.

    PROFILE is one of the paper's experiments: one-direction (Table II), swing (Table III),
    fast (Table IV). The true angle is written too (channel truth). Every RigConfig field is an
    option (e.g. --tilt-delay-s 0.2 --tilt-filter first_order --tilt-bandwidth-hz 0.3).
    """
    from tiltlog.commands.simulate import simulate_command

    simulate_command(profile, out_path, ros2=ros2, options=options)


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point."""
    from tiltlog.malloc import keep_freed_memory, no_numpy_hugepages
    from tiltlog.parallel import limit_command_blas

    keep_freed_memory()   # process settings, so here and not on import (see tiltlog.malloc, tiltlog.parallel)
    no_numpy_hugepages()
    limit_command_blas()
    cli.main(args=argv, prog_name="tiltlog")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
