"""What :func:`tiltlog.sysid.identify.identify` returns, and its form in a parameter file.

The parameter file
------------------
:meth:`Identification.to_dict` is the ``identify --json`` object and the ``[identified]``
table of ``params.toml`` (keys whose value is ``None`` are unknown; a TOML writer drops
them). :meth:`Identification.from_dict` reads it back as an :class:`IdentifiedSensor`,
which has the same figures (``model``, ``delay_s``, ``delay_samples``, ``group_delay_s``,
``bandwidth_hz``, ...) without the measurement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tiltlog.sysid.band import SEPARATION_WARNING_START
from tiltlog.sysid.delay import DelayEstimate
from tiltlog.sysid.fit import BodeFit
from tiltlog.sysid.frequency import FrequencyResponse
from tiltlog.sysid.gyro import GyroCheck
from tiltlog.sysid.gyro_lag import GyroLag
from tiltlog.sysid.gyro_scale import GyroScale
from tiltlog.sysid.model import SensorModel
from tiltlog.sysid.refine import TimeDomainFit

__all__ = ["Identification", "IdentifiedSensor"]


def _finite_or_none(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


class _Figures:
    """Figures derived from ``model`` and ``sample_rate_hz`` (shared by both result types)."""

    model: SensorModel
    sample_rate_hz: float

    @property
    def delay_s(self) -> float:
        """Pure delay in seconds (the model's delay term)."""
        return float(self.model.delay_s)

    @property
    def delay_samples(self) -> int:
        """Pure delay in samples of the base rate, ``N = round(delay_s * rate)``."""
        return int(round(self.delay_s * self.sample_rate_hz))

    @property
    def group_delay_s(self) -> float:
        """Low-frequency group delay in seconds: pure delay plus the lag's own group delay."""
        return float(self.model.group_delay_s)

    @property
    def group_delay_samples(self) -> int:
        """Group delay in samples of the base rate."""
        return int(round(self.group_delay_s * self.sample_rate_hz))

    @property
    def bandwidth_hz(self) -> float:
        """-3 dB frequency of the sensor's lag in Hz (inf when no lag was identified)."""
        return float(self.model.bandwidth_hz)


@dataclass(frozen=True)
class IdentifiedSensor(_Figures):
    """The identification as stored in a parameter file (no measurement attached).

    Attributes
    ----------
    sample_rate_hz : float
        Base rate of the log it came from (the rate ``delay_samples`` counts in).
    model : SensorModel
        The tilt sensor model; ``model.delay_s`` is the pure delay.
    quality : float
        0..1, see :attr:`Identification.quality`.
    gyro_bias_dps : float or None
    gyro_saturation_fraction : float
    reference : str
    warnings : tuple of str
    gyro_scale : float
        The gyro reads ``gyro_scale`` times the encoder's rate (1 when unknown: older files).
    gyro_scale_interval : tuple of float
        Its 90 % interval (NaN when unknown).
    """

    sample_rate_hz: float
    model: SensorModel
    quality: float = float("nan")
    gyro_bias_dps: float | None = None
    gyro_saturation_fraction: float = 0.0
    reference: str = ""
    warnings: tuple[str, ...] = ()
    gyro_scale: float = 1.0
    gyro_scale_interval: tuple[float, float] = (float("nan"), float("nan"))

    @property
    def gyro_scale_correction(self) -> float:
        """What ``model`` divides the gyro by: the scale when 1 lies outside its interval, else 1."""
        return GyroScale(self.gyro_scale, self.gyro_scale_interval).correction

    def to_dict(self) -> dict:
        """The same keys as :meth:`Identification.to_dict` that this object holds."""
        return {
            "sample_rate_hz": float(self.sample_rate_hz),
            "reference": self.reference,
            "delay_s": float(self.delay_s),
            "delay_samples": self.delay_samples,
            "group_delay_s": float(self.group_delay_s),
            "group_delay_samples": self.group_delay_samples,
            "bandwidth_hz": _finite_or_none(self.bandwidth_hz),
            "model": self.model.to_dict(),
            "gyro_bias_dps": _finite_or_none(self.gyro_bias_dps),
            "gyro_saturation_fraction": float(self.gyro_saturation_fraction),
            "quality": _finite_or_none(self.quality),
            "gyro_scale": _finite_or_none(self.gyro_scale),
            "gyro_scale_low": _finite_or_none(self.gyro_scale_interval[0]),
            "gyro_scale_high": _finite_or_none(self.gyro_scale_interval[1]),
            "gyro_scale_correction": float(self.gyro_scale_correction),
            "warnings": list(self.warnings),
        }


@dataclass(frozen=True, eq=False)
class Identification(_Figures):
    """Everything :func:`identify` learnt from a log.

    Attributes
    ----------
    sample_rate_hz : float
        The log's base rate.
    delay : DelayEstimate
        Correlation delay (start value of the fit; the model's delay when there is no fit).
    fit : BodeFit or None
        The Bode fit; None only when no frequency response could be measured against the
        gyro (then the model is a pure delay equal to the correlation delay, with a warning).
    gyro : GyroCheck
    warnings : tuple of str
        Identification and gyro warnings, one sentence each.
    reference : str
        ``"encoder"`` or ``"gyro"``.
    gyro_lag : GyroLag or None
        The gyro's own lag (against the encoder).
    refined : TimeDomainFit or None
        The Bode fit refined in the time domain against the encoder; when present, its model is
        the identified one (chosen by held-out prediction, with 90 % intervals).
    gyro_scale : GyroScale or None
        The gyro's scale against the encoder, with its interval.
    excited_band_hz : tuple of float or None
        Lowest and highest frequency where the coherence of tilt and reference is significant
        (over all logs).
    n_logs : int
        How many logs were identified together.
    """

    sample_rate_hz: float
    delay: DelayEstimate
    fit: BodeFit | None
    gyro: GyroCheck
    warnings: tuple[str, ...] = ()
    reference: str = "encoder"
    gyro_lag: GyroLag | None = None
    refined: TimeDomainFit | None = None
    gyro_scale: GyroScale | None = None
    excited_band_hz: tuple[float, float] | None = None
    n_logs: int = 1

    @property
    def intervals(self) -> dict:
        """90 % intervals, ``name -> (low, high)``: the model's figures, ``gyro_lag_s`` and ``gyro_scale``."""
        out = {} if self.refined is None or self.refined.intervals is None else dict(self.refined.intervals.ranges)
        if self.gyro_lag is not None and all(math.isfinite(v) for v in self.gyro_lag.interval_s):
            out["gyro_lag_s"] = tuple(self.gyro_lag.interval_s)
        if self.gyro_scale is not None:
            out["gyro_scale"] = tuple(self.gyro_scale.interval)
        return out

    @property
    def gyro_lag_s(self) -> float:
        """The gyro's own first-order lag in seconds (NaN without an encoder)."""
        return float("nan") if self.gyro_lag is None else float(self.gyro_lag.lag_s)

    @property
    def model(self) -> SensorModel:
        """The identified sensor model (``delay_s`` is the pure delay)."""
        if self.refined is not None:
            return self.refined.model
        if self.fit is not None:
            return self.fit.model
        return SensorModel("none", delay_s=self.delay.delay_s)

    @property
    def response(self) -> FrequencyResponse | None:
        """The measured frequency response (None without a fit)."""
        return None if self.fit is None else self.fit.response

    @property
    def quality(self) -> float:
        """0..1: the smaller of the correlation peak and the median coherence over the fit band."""
        if self.fit is None or self.fit.used is None:
            return float(self.delay.quality)
        return float(min(self.delay.quality, np.median(self.fit.response.coherence[self.fit.used])))

    @property
    def family_chosen_by(self) -> str:
        """How the lag family was chosen: ``"held_out"`` (blocked cross-validation in time), ``"bic"``
        (the Bode fits' BIC only), ``"none"`` (no fit: a pure delay)."""
        if self.refined is not None and self.refined.holdout is not None:
            return "held_out"
        return "bic" if self.fit is not None else "none"

    @property
    def delay_lag_warning(self) -> str | None:
        """The warning that the excited band does not split pure delay from lag (None when it does)."""
        return next((w for w in self.warnings if w.startswith(SEPARATION_WARNING_START)), None)

    def summary(self) -> IdentifiedSensor:
        """The figures a parameter file keeps."""
        return IdentifiedSensor(
            sample_rate_hz=self.sample_rate_hz,
            model=self.model,
            quality=self.quality,
            gyro_bias_dps=self.gyro.bias_dps,
            gyro_saturation_fraction=self.gyro.saturation_fraction,
            reference=self.reference,
            warnings=self.warnings,
            gyro_scale=1.0 if self.gyro_scale is None else self.gyro_scale.scale,
            gyro_scale_interval=(math.nan, math.nan) if self.gyro_scale is None else self.gyro_scale.interval,
        )

    def to_dict(self) -> dict:
        """The ``identify --json`` object (JSON-safe: unknown numbers are ``None``)."""
        d = self.summary().to_dict()
        fit = self.fit
        d.update(
            {
                "correlation_delay_s": float(self.delay.delay_s),
                "correlation_quality": float(self.delay.quality),
                "gain": None if fit is None else float(fit.gain),
                "band_hz": None if fit is None else [float(fit.band_hz[0]), float(fit.band_hz[1])],
                "gyro_bias_rest_dps": _finite_or_none(self.gyro.bias_rest_dps),
                "gyro_bias_source": self.gyro.bias_source,
                "gyro_rest_fraction": float(self.gyro.rest_fraction),
                "gyro_saturation_dps": _finite_or_none(self.gyro.saturation_dps),
                "gyro_sign_ok": bool(self.gyro.sign_ok),
                "gyro_unit_ratio": _finite_or_none(self.gyro.unit_ratio),
                "gyro_lag_s": _finite_or_none(self.gyro_lag_s),
                "time_domain_residual_deg": None if self.refined is None else _finite_or_none(self.refined.rms_residual_deg),
                "excited_band_hz": None if self.excited_band_hz is None else [float(v) for v in self.excited_band_hz],
                "intervals": {k: [_finite_or_none(v) for v in r] for k, r in self.intervals.items()},
                "interval_level": 0.9,
                "family_held_out_sse_deg2": None if self.refined is None or self.refined.holdout is None
                else {k: _finite_or_none(v) for k, v in self.refined.holdout.sse.items()},
                "family_equivalent": None if self.refined is None or self.refined.holdout is None
                else list(self.refined.holdout.equivalent),
                "family_plausible": None if self.refined is None or self.refined.holdout is None
                else list(self.refined.holdout.plausible),
                "family_chosen_by": self.family_chosen_by,
                "delay_lag_warning": self.delay_lag_warning,
                "n_logs": int(self.n_logs),
            }
        )
        return d

    @classmethod
    def from_dict(cls, d: dict) -> IdentifiedSensor:
        """Read a :meth:`to_dict` object (or a params.toml ``[identified]`` table) back.

        Raises
        ------
        NotIdentifiable
            Never; a malformed table raises ``KeyError``/``ValueError`` for the params reader to
            turn into a :class:`~tiltlog.errors.ParamsError`.
        """
        m = dict(d["model"])
        if "delay_s" not in m:
            m["delay_s"] = d["delay_s"]
        return IdentifiedSensor(
            sample_rate_hz=float(d["sample_rate_hz"]),
            model=SensorModel.from_dict(m),
            quality=float(d["quality"]) if d.get("quality") is not None else float("nan"),
            gyro_bias_dps=None if d.get("gyro_bias_dps") is None else float(d["gyro_bias_dps"]),
            gyro_saturation_fraction=float(d.get("gyro_saturation_fraction") or 0.0),
            reference=str(d.get("reference", "")),
            warnings=tuple(d.get("warnings", ())),
            gyro_scale=float(d["gyro_scale"]) if d.get("gyro_scale") is not None else 1.0,
            gyro_scale_interval=tuple(float(d[k]) if d.get(k) is not None else math.nan
                                      for k in ("gyro_scale_low", "gyro_scale_high")),
        )
