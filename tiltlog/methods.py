"""One record per fusion method: everything the rest of tiltlog needs to know about it.

Light to import (no numpy): the CLI reads its choices and help here. Each method's body
imports its filter module when it first runs.

``run_method`` calls :attr:`Method.run`; the CLI's choices and help, ``tune``'s search
space, the report's titles, the figures' colours, ``paramset`` and ``export`` all read
:data:`REGISTRY`. To add a method, write its module, add one :class:`Method` here, its
per-sample twin in :mod:`tiltlog.filters.reference` and a test (docs/ARCHITECTURE.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Mapping

from tiltlog.errors import ParamsError

if TYPE_CHECKING:
    import numpy as np

    from tiltlog.filters.base import FilterParams
    from tiltlog.sysid.model import SensorModel

__all__ = ["Method", "Inputs", "REGISTRY", "METHODS", "FUSED_METHODS", "DELAY_METHODS", "method"]


@dataclass(frozen=True)
class Inputs:
    """What a method's :attr:`Method.run` receives: the log's arrays after the input corrections.

    ``gyro_dps`` is the corrected gyro (with the rebuilt peaks' integral corrections),
    ``rate_dps`` the corrected rate without them (for derivatives), ``tilt_new`` the mask of
    fresh tilt samples, ``sensor`` the identified sensor (``None`` unless given).
    """

    tilt_deg: np.ndarray
    gyro_dps: np.ndarray
    rate_dps: np.ndarray
    dt_s: float
    tilt_new: np.ndarray
    sensor: SensorModel | None


#: A method's body: (inputs, params) -> (theta_deg, bias_dps or None).
Runner = Callable[["Inputs", "FilterParams"], "tuple[np.ndarray, np.ndarray | None]"]

_GYRO = ("gyro_lag_s", "gyro_range_dps", "gyro_scale")
_KF = ("A1_deg2", "q_angle_deg2", "q_bias_dps2", "p0_bias_dps2") + _GYRO
_Q = ("A1_deg2", "q_angle_deg2_per_s", "q_bias_dps2_per_s")


@dataclass(frozen=True)
class Method:
    """One fusion method.

    Attributes
    ----------
    name : str
        The name on the command line, in params files and in metrics.json.
    title : str
        One line for report.md's error table.
    run : Runner
        The method's body, called by :func:`tiltlog.filters.run_method` after the input corrections.
    params : tuple of str
        The :class:`FilterParams` fields it uses (the rest are ignored; ``api.fuse`` refuses them).
    searched : tuple of str
        The rate-free parameters ``tune`` searches (empty: not tunable).
    compensates_delay : bool
        Uses ``delay_samples`` (the identified group delay in samples unless given).
    needs_sensor : bool
        Needs the identified :class:`SensorModel` (``model``).
    colour : str
        Its line colour in the figures (a matplotlib colour; the shipped methods have Okabe-Ito hues, told
        apart by colour-blind readers, each with its own dash pattern too: ``tiltlog.render.words``).
    exportable : bool
        ``tiltlog export`` can write it as C.
    fused : bool
        A fusion of tilt and gyro (not one sensor alone): the methods the recommendation picks from.
    """

    name: str
    title: str
    run: Runner
    params: tuple[str, ...]
    searched: tuple[str, ...] = ()
    compensates_delay: bool = False
    needs_sensor: bool = False
    colour: str = "tab:gray"
    exportable: bool = True
    fused: bool = True


def _tilt(x: Inputs, p: FilterParams):
    from tiltlog.filters.simple import tilt_only

    return tilt_only(x.tilt_deg), None


def _gyro(x: Inputs, p: FilterParams):
    from tiltlog.filters.simple import gyro_integral

    return gyro_integral(x.tilt_deg, x.gyro_dps, x.dt_s), None


def _cf(x: Inputs, p: FilterParams):
    from tiltlog.filters.complementary import complementary

    return complementary(x.tilt_deg, x.gyro_dps, x.dt_s, p.beta_rad_s, p.delay_samples), None


def _kf(x: Inputs, p: FilterParams):
    from tiltlog.filters.kalman import kalman

    return kalman(x.tilt_deg, x.gyro_dps, x.dt_s, p.A1_deg2, p.q_angle_deg2, p.q_bias_dps2, tilt_new=x.tilt_new,
                  p0_bias_dps2=p.p0_bias_dps2)


def _mkf(x: Inputs, p: FilterParams):
    from tiltlog.filters.modified import modified_kalman

    return modified_kalman(x.tilt_deg, x.gyro_dps, x.dt_s, p.A1_deg2, p.q_angle_deg2, p.q_bias_dps2,
                           p.delay_samples, A2_deg2=p.A2_deg2, tilt_new=x.tilt_new, p0_bias_dps2=p.p0_bias_dps2)


def _paper(x: Inputs, p: FilterParams):
    from tiltlog.filters.modified import paper_scheme

    return paper_scheme(x.tilt_deg, x.gyro_dps, x.dt_s, p.beta_rad_s, p.A1_deg2, p.q_angle_deg2, p.q_bias_dps2,
                        p.delay_samples, A2_deg2=p.A2_deg2, p0_bias_dps2=p.p0_bias_dps2)


def _horizon(x: Inputs, p: FilterParams):
    from tiltlog.filters.horizon import delayed_horizon

    return delayed_horizon(x.tilt_deg, x.gyro_dps, x.dt_s, p.A1_deg2, p.q_angle_deg2, p.q_bias_dps2,
                           p.delay_samples, tilt_new=x.tilt_new, p0_bias_dps2=p.p0_bias_dps2)


def _model(x: Inputs, p: FilterParams):
    from tiltlog.filters.inputs import remove_dynamic_acceleration
    from tiltlog.filters.lagmodel import model_kalman

    # the sensor's identified dynamic-acceleration term (lever arm), taken out with the gyro
    tilt = remove_dynamic_acceleration(x.tilt_deg, x.rate_dps, x.dt_s, x.sensor)  # theta'' from the rate
    return model_kalman(tilt, x.gyro_dps, x.dt_s, x.sensor, p.A1_deg2, p.q_angle_deg2, p.q_bias_dps2,
                        tilt_new=x.tilt_new, p0_bias_dps2=p.p0_bias_dps2)


_ALL = (
    Method("tilt", "raw tilt sensor (before)", _tilt, (), colour="#8c8c8c", exportable=False, fused=False),
    Method("gyro", "integrated gyro", _gyro, _GYRO, colour="#a08c00", fused=False),
    Method("cf", "complementary filter (eq. 34-35), still delayed", _cf, ("beta_rad_s", "delay_samples") + _GYRO,
           searched=("beta_rad_s",), compensates_delay=True, colour="#E69F00"),
    Method("kf", "standard Kalman filter, delay ignored", _kf, _KF, searched=_Q, colour="#56B4E9"),
    Method("mkf", "modified Kalman filter (eq. 30-33) on the raw tilt", _mkf, _KF + ("A2_deg2", "delay_samples"),
           searched=_Q, compensates_delay=True, colour="#CC79A7"),
    Method("paper", "paper's scheme: CF pre-filter + modified KF (Fig. 9)", _paper,
           ("beta_rad_s",) + _KF + ("A2_deg2", "delay_samples"), searched=("beta_rad_s",) + _Q,
           compensates_delay=True, colour="#D55E00"),
    Method("horizon", "delayed-horizon Kalman filter + output predictor", _horizon, _KF + ("delay_samples",),
           searched=_Q, compensates_delay=True, colour="#009E73"),
    Method("model", "Kalman filter with the identified sensor lag + delay", _model, _KF, searched=_Q,
           needs_sensor=True, colour="#0072B2"),
)

#: Every method by name, in the order tables and figures show them.
REGISTRY: Mapping[str, Method] = {m.name: m for m in _ALL}
#: Their names.
METHODS: tuple[str, ...] = tuple(REGISTRY)
#: The fusion methods (not one sensor alone).
FUSED_METHODS: tuple[str, ...] = tuple(m.name for m in _ALL if m.fused)
#: The methods that compensate the delay by ``delay_samples``.
DELAY_METHODS: tuple[str, ...] = tuple(m.name for m in _ALL if m.compensates_delay)


def method(name: str) -> Method:
    """The :class:`Method` called ``name``; a :class:`~tiltlog.errors.ParamsError` naming the choices if none."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise ParamsError(f"unknown method {name!r}; expected one of {', '.join(METHODS)}") from None
