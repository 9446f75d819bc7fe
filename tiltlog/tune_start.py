"""``tune``'s starting values from the data (step 1 of :mod:`tiltlog.tune`): one identification for all
tuning logs, ``q_angle`` / ``q_bias`` from the gyro's Allan deviation, ``A1`` from the tilt sensor's noise,
``beta`` from the identified bandwidth (geometric means over several logs), each method's own start
(its gyro lag and rail), and the paper's defaults the tuned methods are compared with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from tiltlog.filters import default_params
from tiltlog.log import Log
from tiltlog.paramset import Identified, ParamSet, table_from_params
from tiltlog.resolve import log_evidence, resolve_filter
from tiltlog.sysid.noise import gyro_noise, tilt_noise_var

__all__ = ["StartingValues", "identify_for_tuning", "starting_params", "method_start", "paper_default_table",
           "cli_default_start"]


@dataclass(frozen=True)
class StartingValues:
    """Data-driven starting values (a rate-free method table) and where each came from."""

    table: Mapping[str, float]
    sources: Mapping[str, str]


def identify_for_tuning(logs: Sequence[Log]) -> Identified:
    """One identification for all tuning logs.

    ``tiltlog.sysid.identify.identify`` fits one sensor model to all of them; the gyro's rail is
    the rig's: the first clipping level seen in any of the logs.
    """
    from tiltlog.sysid.identify import identify

    ident = Identified.from_identification(identify(list(logs) if len(logs) > 1 else logs[0]))
    if not math.isfinite(ident.gyro_range_dps):
        seen = [lg.gyro_saturation_dps for lg in logs if lg.gyro_saturation_dps]
        if seen:
            ident = Identified(ident.sensor, {**ident.figures, "gyro_saturation_dps": float(seen[0])})
    return ident


def _log_start(log: Log, identified: Identified) -> tuple[dict, dict]:
    base = default_params(log, identified.sensor, delay_samples=identified.group_delay_samples(log.sample_rate_hz))
    d = base.to_dict()
    sources = {}
    allan = gyro_noise(log)
    if math.isfinite(allan.arw_dps_rt_hz) and allan.arw_dps_rt_hz > 0:
        d["q_angle_deg2"] = allan.q_angle_deg2(log.dt_s)
        sources["q_angle_deg2_per_s"] = f"Allan deviation ({allan.source}): N = {allan.arw_dps_rt_hz:.3g} deg/s/sqrt(Hz)"
    if math.isfinite(allan.rrw_dps_rt_s) and allan.rrw_dps_rt_s > 0:
        d["q_bias_dps2"] = allan.q_bias_dps2(log.dt_s)
        sources["q_bias_dps2_per_s"] = f"Allan deviation ({allan.source}): K = {allan.rrw_dps_rt_s:.3g} deg/s/sqrt(s)"
    var, how = tilt_noise_var(log, identified.sensor)
    if math.isfinite(var) and var > 0:
        d["A1_deg2"] = var
        sources["A1_deg2"] = f"tilt noise ({how}): {math.sqrt(var):.3g} deg rms"
    table = table_from_params(type(base).from_dict(d), log.sample_rate_hz)
    table["delay_s"] = identified.group_delay_s  # exact, not rounded to this log's samples
    return table, sources


def starting_params(logs: Log | Sequence[Log], identified: Identified) -> StartingValues:
    """Starting values of every parameter from the data (see the module docstring)."""
    logs = [logs] if isinstance(logs, Log) else list(logs)
    per_log = [_log_start(lg, identified) for lg in logs]
    table = dict(per_log[0][0])
    sources = {k: v for k, v in per_log[0][1].items()}
    if len(logs) > 1:
        for k in ("A1_deg2", "q_angle_deg2_per_s", "q_bias_dps2_per_s"):
            table[k] = float(np.exp(np.mean([np.log(t[k]) for t, _ in per_log])))
            if k in sources:
                sources[k] = f"geometric mean over {len(logs)} logs; first: " + sources[k]
    bw = identified.sensor.bandwidth_hz
    if math.isfinite(bw) and bw > 0:
        table["beta_rad_s"] = float(np.clip(2 * math.pi * bw, 0.05, 50.0))
        sources["beta_rad_s"] = f"identified bandwidth {bw:.3g} Hz"
    sources["delay_s"] = f"identified group delay {1e3 * identified.group_delay_s:.1f} ms"
    return StartingValues(table, sources)


def method_start(start: StartingValues, method: str, log: Log, identified: Identified) -> dict:
    """``start`` plus what ``method`` runs with by default beyond the shared values.

    That is the gyro's lag and clipping level: :func:`~tiltlog.resolve.resolve_filter` gives
    ``model`` the identified ones and the paper's methods none. A search that started without them
    would tune ``model`` around a 10 ms-late (or clipped) gyro, with A1 and q_angle pushed to
    trusting the tilt.
    """
    ps = ParamSet(identified=identified)
    r = resolve_filter(method, log_evidence(log, ps, identify=False), ps, choose=False).params
    t = {k: v for k, v in start.table.items() if k not in ("gyro_lag_s", "gyro_range_dps", "gyro_scale")}
    t["gyro_lag_s"] = r.gyro_lag_s
    t["gyro_scale"] = r.gyro_scale
    if method == "model" and math.isfinite(identified.gyro_range_dps):
        t["gyro_range_dps"] = identified.gyro_range_dps
    return t


def paper_default_table(log: Log, identified: Identified) -> dict:
    """The paper's defaults (beta 1 rad/s, A1 0.5 deg^2, data-sheet gyro noise) with the identified group delay."""
    p = default_params(log, identified.sensor, delay_samples=identified.group_delay_samples(log.sample_rate_hz))
    t = table_from_params(p, log.sample_rate_hz)
    t["delay_s"] = identified.group_delay_s
    return t


def cli_default_start(method: str, log: Log, identified: Identified) -> dict:
    """The untuned CLI defaults as a start for ``method`` (what ``fuse`` / ``report`` without a params file run on
    ``log`` with ``identified``): the paper's defaults, the identified group delay, ``model``'s gyro lag / rail /
    scale. ``tune`` starts from these when the data-driven start is worse on the tuning logs."""
    return method_start(StartingValues(paper_default_table(log, identified), {}), method, log, identified)
