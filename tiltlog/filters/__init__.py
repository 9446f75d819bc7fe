"""Delay-compensating tilt fusion filters: the paper's, exactly, and stronger ones beside them.

Every method is causal (the estimate at ``k`` uses no sample after ``k``) and each
Kalman-type filter is a pure function of arrays whose gain sequence is computed
once and whose state recursion runs vectorised (see :mod:`tiltlog.filters._engine`).

=========  ==================================================================
name       what it is
=========  ==================================================================
tilt       the raw tilt sensor
gyro       the gyro integrated from the first tilt sample
cf         complementary filter, eq. 34-35 (output still delayed)
kf         standard KF on the eq. 24-25 model, ignoring the delay
mkf        the paper's modified KF on the raw tilt, eq. 30-33
paper      Fig. 9: cf pre-filter -> mkf post-filter
horizon    exact delayed-horizon KF with an output predictor
model      delayed-horizon KF that also models the identified sensor lag (and
           takes the identified dynamic acceleration out of the tilt with the gyro)
=========  ==================================================================
"""

from __future__ import annotations

import math
from typing import Any

from tiltlog import defaults
from tiltlog.defaults import GYRO_NOISE_DENSITY_DPS_RTHZ, GYRO_RATE_RANDOM_WALK_DPS_RTS
from tiltlog.errors import ParamsError
from tiltlog.filters.base import Estimate, FilterParams
from tiltlog.filters.complementary import complementary
from tiltlog.filters.inputs import (compensate_gyro_lag, rebuild_clipped_gyro, rebuild_clipped_gyro_parts,
                                      remove_dynamic_acceleration)
from tiltlog.filters.horizon import delayed_horizon
from tiltlog.filters.kalman import kalman
from tiltlog.filters.lagmodel import model_kalman
from tiltlog.filters.modified import modified_kalman, paper_scheme
from tiltlog.methods import DELAY_METHODS, FUSED_METHODS, METHODS, REGISTRY, Inputs, Method, method
from tiltlog.filters.simple import gyro_integral, tilt_only
from tiltlog.log import Log
from tiltlog.sysid.model import SensorModel
from tiltlog.timebase import to_samples_dt

__all__ = [
    "METHODS", "REGISTRY", "FUSED_METHODS", "DELAY_METHODS", "Method", "method",
    "FilterParams", "Estimate", "run_method", "default_params", "params_used",
    "complementary", "kalman", "modified_kalman", "paper_scheme", "delayed_horizon", "model_kalman",
    "gyro_integral", "tilt_only", "compensate_gyro_lag", "rebuild_clipped_gyro", "rebuild_clipped_gyro_parts",
    "remove_dynamic_acceleration",
]



def params_used(name: str) -> tuple[str, ...]:
    """Names of the :class:`FilterParams` fields that method ``name`` uses."""
    return method(name).params


def default_params(log: Log, sensor: SensorModel | None = None, delay_samples: int | None = None) -> FilterParams:
    """Sensible first-run parameters for ``log``, scaled to its sample rate.

    * ``beta_rad_s = 1`` (the paper's crossover);
    * ``A1_deg2 = 0.5`` (CMPS10: ~1 deg accuracy, a fraction of a degree of scatter);
    * ``q_angle_deg2 = (0.03 deg/s/sqrt(Hz))^2 * Ts`` (gyro white noise over one sample);
    * ``q_bias_dps2 = (0.003 deg/s/sqrt(s))^2 * Ts`` (rate random walk over one sample);
    * ``delay_samples``: the argument if given, else the sensor's group delay
      (pure delay plus lag) in samples when ``sensor`` is given, else 0.
    """
    dt = log.dt_s
    if delay_samples is None:
        delay_samples = defaults.DELAY_SAMPLES if sensor is None else to_samples_dt(sensor.group_delay_s, dt)
    return FilterParams(
        beta_rad_s=defaults.BETA_RAD_S,
        A1_deg2=defaults.A1_DEG2,
        A2_deg2=defaults.A2_DEG2,
        q_angle_deg2=GYRO_NOISE_DENSITY_DPS_RTHZ ** 2 * dt,
        q_bias_dps2=GYRO_RATE_RANDOM_WALK_DPS_RTS ** 2 * dt,
        delay_samples=int(delay_samples),
    )


def run_method(name: str, log: Log, params: FilterParams, sensor: SensorModel | None = None) -> Estimate:
    """Run fusion method ``name`` on ``log``.

    Parameters
    ----------
    name : str
        One of :data:`METHODS`.
    log : Log
        The log (tilt, gyro, ``tilt_new`` mask, rate).
    params : FilterParams
        Parameters; the delay-only methods (cf, mkf, paper, horizon) use
        ``params.delay_samples``; ``kf`` ignores the delay. Every method but ``tilt``
        first reconstructs the stretches where the gyro sits on a rail of
        ``params.gyro_range_dps`` (default inf: none), then compensates a gyro lag of
        ``params.gyro_lag_s`` (default 0) and divides the rate by ``params.gyro_scale``
        (default 1; every correction is linear, so the order of the last two does not matter).
    sensor : SensorModel or None
        The identified sensor (required by ``model``, which takes its pure delay and
        lag from it and ignores ``params.delay_samples``).

    Returns
    -------
    Estimate

    Raises
    ------
    ParamsError
        Unknown method, ``model`` without a sensor, or invalid parameters.
    """
    m = method(name)
    used = m.params
    if not isinstance(params, FilterParams):
        raise ParamsError(f"params must be a FilterParams, got {type(params).__name__}")
    p = params
    dt = log.dt_s
    tilt, gyro, new = log.tilt_deg, log.gyro_dps, log.tilt_new
    rate = gyro  # the corrected rate without the rebuilt peaks' integral corrections (for derivatives)
    corrected = False
    if "gyro_scale" in used:  # every method that reads the gyro
        # the rail clips the gyro's (lagged) output, so the clipped peaks are rebuilt first
        correction = None
        if math.isfinite(p.gyro_range_dps):
            gyro, correction = rebuild_clipped_gyro_parts(gyro, dt, p.gyro_range_dps)
        if p.gyro_lag_s > 0:
            gyro = compensate_gyro_lag(gyro, dt, p.gyro_lag_s)
        rate = gyro
        if correction is not None:  # integral corrections: after the lag's derivative, not through it
            gyro = gyro + correction
        if p.gyro_scale != 1.0:     # the reading is scale x rate (+ bias): an input correction
            gyro, rate = gyro / p.gyro_scale, rate / p.gyro_scale
        corrected = correction is not None or p.gyro_lag_s > 0 or p.gyro_scale != 1.0 or m.needs_sensor
    if m.needs_sensor and sensor is None:
        raise ParamsError(f"method {name!r} needs the identified sensor model (run identify first)")
    theta, bias = m.run(Inputs(tilt, gyro, rate, dt, new, sensor), p)
    used_params: dict[str, Any] = {k: getattr(p, k) for k in used}
    if m.needs_sensor and sensor is not None:  # (None raised above)
        used_params.update({f"sensor_{k}": v for k, v in sensor.to_dict().items()})
    return Estimate(method=name, t_s=log.t_s, theta_deg=theta, bias_dps=bias, params=used_params,
                    gyro_corrected_dps=gyro if corrected else None)
