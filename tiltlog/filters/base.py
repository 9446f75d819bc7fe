"""Parameters and result type shared by every filter family.

Conventions used by every filter in :mod:`tiltlog.filters`
----------------------------------------------------------
* Units: seconds, degrees, degrees per second (suffixes ``_s``, ``_deg``, ``_dps``).
* Time axis: sample ``k`` of the log's grid (the gyro's own samples), step ``Ts = 1 / sample_rate_hz``.
* **Bias sign.** ``bias_dps`` is the gyro bias in the sense of the paper's eq. 1,
  ``omega_gyro = omega_true + b``: a gyro that reads 0.5 deg/s too high has
  ``bias_dps = +0.5``.  The paper's state model (eq. 16) writes ``+ b``; here the
  state carries the eq. 1 sign, so the discrete model (eq. 24) reads::

      theta_k = theta_{k-1} + Ts * (u_{k-1} - b_{k-1}) + w1      u = omega_gyro
      b_k     = b_{k-1} + w2

  i.e. ``F = [[1, -Ts], [0, 1]]``, ``G = [Ts, 0]``, ``H = [1, 0]``.  This
  discretisation is exact for a gyro held constant over each sample (A is nilpotent).
* Measurement: the tilt sample that arrives at ``k`` measures ``theta_{k-N}``
  (``N = delay_samples``) with variance ``A1_deg2``.
* Causality: the estimate at ``k`` uses tilt samples up to ``k`` and gyro samples
  up to ``k - 1`` (the gyro sample ``u_k`` drives the step ``k -> k+1``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from tiltlog import defaults
from tiltlog.errors import ParamsError

__all__ = ["FilterParams", "Estimate", "as_signal_pair"]


@dataclass(frozen=True)
class FilterParams:
    """Tuning parameters of the fusion filters, with the paper's names.

    Attributes
    ----------
    beta_rad_s : float
        Crossover of the complementary filter (eq. 34-35), rad/s.  Default 1 rad/s,
        the paper's choice (near the tilt sensor's usable band).
    A1_deg2 : float
        Measurement variance of a tilt sample, deg^2.  For ``mkf``/``paper`` it is the
        variance at the update instants (the paper's A1); for ``kf``, ``horizon`` and
        ``model`` the variance of every fused tilt sample.  Default 0.5 deg^2: the
        CMPS10 is specified at ~1 deg accuracy with 0.1 deg resolution, so its
        short-term scatter is a fraction of a degree (0.7 deg rms).
    A2_deg2 : float
        ``mkf`` measurement variance between update instants, deg^2.  Default ``inf``:
        the gain is zero between updates and M = F^(N-1) (eq. 33).
    q_angle_deg2 : float
        Discrete process-noise variance of the angle per sample, deg^2 (the gyro's
        white noise integrated over one sample).  The class default is 1e-5 deg^2;
        :func:`tiltlog.filters.default_params` sets ``(0.03 deg/s/sqrt(Hz))^2 * Ts``
        (9e-6 deg^2 at 100 Hz: the MLX90609's noise density).
    q_bias_dps2 : float
        Discrete process-noise variance of the bias per sample, (deg/s)^2 (the rate
        random walk).  Default 1e-7 (deg/s)^2, i.e. 0.003 deg/s/sqrt(s) at 100 Hz
        (:func:`tiltlog.filters.default_params` scales it to the log's rate).
    delay_samples : int
        N, the tilt sensor's delay in samples (the group delay for the delay-only
        methods).  Default 0.
    p0_bias_dps2 : float
        Initial variance of the bias estimate, (deg/s)^2.  Default 1 (deg/s)^2: an
        uncalibrated MEMS gyro's offset is of the order of 1 deg/s.  The initial
        angle is the first tilt sample with variance ``A1_deg2``.
    gyro_lag_s : float
        Time constant of the gyro's own first-order low-pass (MLX90609: 16 Hz, ~10 ms),
        compensated before the gyro is used (:func:`tiltlog.filters.inputs.compensate_gyro_lag`).
        Default 0 (no compensation; the paper's filters do not model it). ``tiltlog`` sets
        it from the identification for the ``model`` method.
    gyro_range_dps : float
        The gyro's clipping level (its rail, both signs), deg/s: stretches on the rail are
        reconstructed before the gyro is used (:func:`tiltlog.filters.inputs.rebuild_clipped_gyro`).
        Default ``inf`` (no clipping; the paper's filters do not model it). ``tiltlog`` sets it
        from the identified saturation for the ``model`` method.
    gyro_scale : float
        The gyro reads ``gyro_scale`` times the true rate (an MPU6050 rig: 0.89-0.92): the rate is
        divided by it after the rail's rebuild (the rail clips the reading). Default 1 (none).
        ``tiltlog`` sets it for ``model`` from the identified scale when 1 lies outside its
        90 % interval.
    """

    beta_rad_s: float = defaults.BETA_RAD_S
    A1_deg2: float = defaults.A1_DEG2
    A2_deg2: float = defaults.A2_DEG2
    q_angle_deg2: float = defaults.Q_ANGLE_DEG2
    q_bias_dps2: float = defaults.Q_BIAS_DPS2
    delay_samples: int = defaults.DELAY_SAMPLES
    p0_bias_dps2: float = defaults.P0_BIAS_DPS2
    gyro_lag_s: float = defaults.GYRO_LAG_S
    gyro_range_dps: float = defaults.GYRO_RANGE_DPS
    gyro_scale: float = defaults.GYRO_SCALE

    def __post_init__(self) -> None:
        for name in ("beta_rad_s", "A1_deg2", "A2_deg2", "q_angle_deg2", "q_bias_dps2", "p0_bias_dps2", "gyro_lag_s",
                     "gyro_range_dps", "gyro_scale"):
            v = getattr(self, name)
            if not isinstance(v, (int, float, np.floating, np.integer)) or isinstance(v, bool):
                raise ParamsError(f"{name} must be a number, got {v!r}")
            if math.isnan(v) or v < 0:
                raise ParamsError(f"{name} must be >= 0, got {v!r}")
        if self.beta_rad_s <= 0 or self.A1_deg2 <= 0:
            raise ParamsError(f"beta_rad_s and A1_deg2 must be > 0, got {self.beta_rad_s!r}, {self.A1_deg2!r}")
        if self.A2_deg2 <= 0:
            raise ParamsError(f"A2_deg2 must be > 0 (inf for none), got {self.A2_deg2!r}")
        if self.gyro_range_dps <= 0:
            raise ParamsError(f"gyro_range_dps must be > 0 (inf for none), got {self.gyro_range_dps!r}")
        if not 0 < self.gyro_scale < math.inf:
            raise ParamsError(f"gyro_scale must be finite and > 0, got {self.gyro_scale!r}")
        for name in ("beta_rad_s", "A1_deg2", "q_angle_deg2", "q_bias_dps2", "p0_bias_dps2", "gyro_lag_s"):
            if math.isinf(getattr(self, name)):
                raise ParamsError(f"{name} must be finite")
        n = self.delay_samples
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ParamsError(f"delay_samples must be an integer >= 0, got {n!r}")
        object.__setattr__(self, "delay_samples", int(n))

    def to_dict(self) -> dict[str, Any]:
        """The parameters as a plain dict (``A2_deg2 = inf`` stays ``math.inf``)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FilterParams:
        """Inverse of :meth:`to_dict`; missing keys take their defaults.

        Raises
        ------
        ParamsError
            On an unknown key or an invalid value.
        """
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ParamsError(f"unknown filter parameter(s) {unknown}; expected some of {sorted(names)}")
        kw = {}
        for k, v in d.items():
            if k == "delay_samples":
                if isinstance(v, float) and v.is_integer():
                    v = int(v)
                kw[k] = v
            else:
                try:
                    kw[k] = float(v)
                except (TypeError, ValueError):
                    raise ParamsError(f"{k} must be a number, got {v!r}") from None
        return cls(**kw)


@dataclass(frozen=True, eq=False)
class Estimate:
    """The output of one filter run.

    Attributes
    ----------
    method : str
        Method name (one of :data:`tiltlog.filters.METHODS`).
    t_s : numpy.ndarray
        Time in seconds, shape (n,), the log's grid.
    theta_deg : numpy.ndarray
        Estimated tilt angle in degrees, shape (n,).
    bias_dps : numpy.ndarray or None
        Estimated gyro bias (eq. 1 sign: ``omega_gyro = omega + b``), deg/s, shape (n,),
        or None for methods without a bias state.
    params : dict
        The parameters actually used (for reports and JSON).
    gyro_corrected_dps : numpy.ndarray or None
        The gyro rate the method integrated after its input corrections (clipped peaks rebuilt,
        the gyro's own lag compensated), deg/s, shape (n,); None when no correction was applied
        (then it is the log's gyro). ``model`` always has it.
    """

    method: str
    t_s: np.ndarray
    theta_deg: np.ndarray
    bias_dps: np.ndarray | None
    params: dict[str, Any]
    gyro_corrected_dps: np.ndarray | None = None

    def quantities(self) -> dict[str, np.ndarray]:
        """Every quantity this estimate has, by unit-suffixed name: ``theta_deg`` and, where the
        method has them, ``bias_dps`` and ``gyro_corrected_dps`` (what ``fuse -o`` writes)."""
        out = {"theta_deg": self.theta_deg}
        if self.bias_dps is not None:
            out["bias_dps"] = self.bias_dps
        if self.gyro_corrected_dps is not None:
            out["gyro_corrected_dps"] = self.gyro_corrected_dps
        return out


def as_signal_pair(tilt_deg: ArrayLike, gyro_dps: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Validate and convert a (tilt, gyro) pair to float64 arrays of one length.

    Raises
    ------
    ParamsError
        When shapes differ, the arrays are empty or hold non-finite values.
    """
    tilt = np.ascontiguousarray(tilt_deg, dtype=float)
    gyro = np.ascontiguousarray(gyro_dps, dtype=float)
    if tilt.ndim != 1 or gyro.shape != tilt.shape:
        raise ParamsError(f"tilt and gyro must be 1-D arrays of one length, got {tilt.shape} and {gyro.shape}")
    if tilt.size == 0:
        raise ParamsError("empty log: no samples to filter")
    if not (np.isfinite(tilt).all() and np.isfinite(gyro).all()):
        raise ParamsError("tilt and gyro must be finite (NaN or inf found)")
    return tilt, gyro
