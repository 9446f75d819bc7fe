"""``tiltlog simulate`` end to end: a :class:`~tiltlog.simulate.RigConfig` from the options, the simulated
recording (:func:`tiltlog.simulate.simulate`), written as CSV, JSON MCAP or ROS 2 MCAP."""

from __future__ import annotations

from typing import Mapping

import click

from tiltlog.commands.session import check_outputs, output

__all__ = ["simulate_command"]


def simulate_command(profile: str, out_path: str, *, ros2: bool = False,
                 options: Mapping[str, object] | None = None) -> None:
    """Simulate ``profile`` on the rig the ``options`` describe and write it to ``out_path``.

    Parameters
    ----------
    profile : {"one-direction", "swing", "fast"}
        The paper's experiment.
    out_path : str
        ``.csv`` or ``.mcap`` (JSON messages; ROS 2 CDR with ``ros2``).
    ros2 : bool
        Write ROS 2 CDR topics (needs ``.mcap``).
    options : Mapping, optional
        :class:`~tiltlog.simulate.RigConfig` fields (None: the default).
    """
    from tiltlog.simulate import RigConfig, simulate

    if out_path.lower().endswith(".csv"):
        fmt = "csv"
        if ros2:
            raise click.BadParameter("--ros2 needs an .mcap output", param_hint="--ros2")
    elif out_path.lower().endswith(".mcap"):
        fmt = "ros2" if ros2 else "mcap"
    else:
        raise click.BadParameter("the output must end in .csv or .mcap", param_hint="-o")
    check_outputs([], output(out_path))
    config = RigConfig(profile=profile, **{k: v for k, v in (options or {}).items() if v is not None})
    rec = simulate(config)
    rec.write(out_path, fmt)
    n = {k: len(c.t_s) for k, c in rec.channels.items()}
    click.echo(f"wrote {out_path} ({fmt}): {config.duration_s:g} s, " + ", ".join(f"{k} {v}" for k, v in n.items()))
