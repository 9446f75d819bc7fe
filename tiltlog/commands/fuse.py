"""``tiltlog fuse`` end to end: check the options against each other and the outputs against the inputs,
read the log and the params file, run one method, write the estimate on the source's clock (CSV, MCAP,
ROS 2, or a copy of the source MCAP), print the errors as text or JSON."""

from __future__ import annotations

import os
from typing import Mapping

import click

from tiltlog.commands.session import (Loader, check_against_log, check_outputs, output, print_json, read_paramset,
                                      warn)
from tiltlog.messages import name_once
from tiltlog.methods import METHODS

__all__ = ["fuse_command"]


def _check_bag_dir_append(log_path: str, out_path: str | None, ros2: bool) -> None:
    """``--append`` on a rosbag2 directory: a new bag directory, ROS 2 estimates only."""
    from tiltlog.io.formats import reader_for

    if reader_for(log_path).name not in ("mcap", "rosbag2"):
        raise click.BadParameter("--append copies MCAP files and rosbag2 directories; LOG is neither",
                                 param_hint="--append")
    if not ros2:
        raise click.BadParameter("a rosbag2 holds ROS 2 (CDR) messages only: append the estimate with --ros2",
                                 param_hint="--append")
    if not out_path or os.path.splitext(out_path)[1].lower() in (".mcap", ".csv", ".db3"):
        raise click.BadParameter("--append on a bag directory writes a new bag directory: -o NEW_DIR",
                                 param_hint="--append")
    if os.path.lexists(out_path):
        raise click.BadParameter(f"{out_path} exists; --append writes a new bag directory", param_hint="-o")


def fuse_command(log_path: str, load: Loader, *, method: str | None = None, params_path: str | None = None,
             out_path: str | None = None, ros2: bool = False, append: bool = False, with_inputs: bool = False,
             as_json: bool = False, skip_s: float | None = None, delay: int | str | None = "auto",
             overrides: Mapping[str, float | None] | None = None, force: bool = False) -> None:
    """Run one fusion method over ``log_path`` as the live filter would have.

    Parameters
    ----------
    log_path : str
        The log.
    load : Loader
        The command's channel options.
    method : str, optional
        A registered method (default: the params file's ``recommended``, else ``paper``).
    params_path : str, optional
        A params file; ``overrides`` win over it.
    out_path : str, optional
        Write the estimate here (``.csv`` or ``.mcap``); ``ros2`` / ``append`` / ``with_inputs`` as ``fuse -h`` says.
    as_json : bool
        Print method, parameters and errors as JSON.
    skip_s : float, optional
        Warm-up left out of the errors, seconds.
    delay : int or "auto"
        The delay N in samples, or the identified one.
    overrides : Mapping, optional
        :class:`~tiltlog.filters.base.FilterParams` fields from the flags (None: not given).
    force : bool
        Run and write even when a blocking finding (the gyro's sign or unit) says the result is wrong;
        without it such a log is refused (:class:`~tiltlog.errors.UnitError`, exit 2) with the fix.
    """
    from tiltlog import api

    if with_inputs and not out_path:
        raise click.UsageError("--inputs needs -o FILE")
    if method is not None and method not in METHODS:
        raise click.BadParameter(f"unknown method {method!r}; choose from {', '.join(METHODS)}", param_hint="--method")
    if with_inputs and ros2:
        raise click.BadParameter("--inputs writes CSV or JSON MCAP columns, not ROS 2 topics", param_hint="--inputs")
    bag_dir = append and os.path.isdir(log_path)
    if bag_dir:
        check_outputs([log_path, params_path], output(out_path))  # an output inside the bag: refused first
        _check_bag_dir_append(log_path, out_path, ros2)
    elif (ros2 or append) and not (out_path and out_path.lower().endswith(".mcap")):
        raise click.BadParameter("--ros2 and --append need -o FILE.mcap (--append on a bag directory: -o NEW_DIR)",
                                 param_hint="--ros2/--append")
    check_outputs([log_path, params_path], output(out_path))
    if append and not bag_dir:
        from tiltlog.io.mcap import is_mcap, mcap_profile

        if not is_mcap(log_path):
            raise click.BadParameter("--append copies the source MCAP or rosbag2 directory; LOG is neither",
                                     param_hint="--append")
        if not ros2 and mcap_profile(log_path) == "ros2":
            raise click.BadParameter("LOG is an MCAP of profile ros2, which allows ROS 2 (CDR) messages only: "
                                     "append the estimate with --ros2", param_hint="--append")
    paramset = read_paramset(params_path)
    log = load(log_path)
    check_against_log(log, log_path, delay=delay, skip_s=skip_s, gyro_lag_s=(overrides or {}).get("gyro_lag_s"))
    flags = {**(overrides or {}), "delay_samples": None if delay == "auto" else delay}
    result = api.fuse(log, method, paramset, skip_s=skip_s, **flags)
    stop = result.blocking
    if stop and not force:
        from tiltlog.errors import UnitError

        raise UnitError(name_once(log_path, "; ".join(f.text for f in stop)
                                  + " -- every estimate would be wrong, so nothing was run (--force runs it anyway)"))
    for w in result.warnings:
        warn(name_once(log_path, w))
    if out_path:
        from tiltlog.io.estimates import csv_time_column, write_estimate_file

        est = result.result.estimate
        inputs = {"gyro_dps": log.gyro_dps, "tilt_deg": log.tilt_deg, "tilt_new": log.tilt_new} if with_inputs else None
        for w in write_estimate_file(out_path, est.method, est.t_s, est.quantities(), t_ns=result.t_ns, ros2=ros2,
                                     append_to=log_path if append else None,
                                     time_column=csv_time_column(log.time_source), inputs=inputs):
            warn(name_once(log_path, w))
    summary = result.to_dict(log_path)
    if as_json:
        print_json(summary)
    else:
        from tiltlog.render.fuse_text import format_fuse

        click.echo(format_fuse(result, log_path))
        if out_path:
            click.echo(f"wrote {out_path}")
