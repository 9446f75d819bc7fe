"""What :func:`tiltlog.sysid.identify.identify` returns, and its form in a parameter file.

The parameter file
------------------
:meth:`Identification.to_dict` is the ``identify --json`` object and the ``[identified]``
table of ``params.toml`` (keys whose value is ``None`` are unknown; a TOML writer drops
them). :meth:`Identification.from_dict` (:meth:`Identified.from_table`) reads it back as an
:class:`Identified`, the one stored form: the sensor model and the same figures (``delay_s``,
``group_delay_s``, ``bandwidth_hz``, the gyro's lag, range and scale, ...) without the measurement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from tiltlog.errors import ParamsError
from tiltlog.findings import Finding, findings_dicts, with_code
from tiltlog.io.params_schema import check_identified
from tiltlog.sysid.delay import DelayEstimate
from tiltlog.sysid.fit import BodeFit
from tiltlog.sysid.frequency import FrequencyResponse
from tiltlog.sysid.gyro import GyroCheck
from tiltlog.sysid.gyro_lag import GyroLag
from tiltlog.sysid.gyro_scale import GyroScale
from tiltlog.sysid.model import SensorModel
from tiltlog.sysid.refine import TimeDomainFit
from tiltlog.timebase import to_samples

__all__ = ["Identification", "Identified"]


def _finite_or_none(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


class _Figures:
    """Figures derived from ``model`` and ``sample_rate_hz`` (of :class:`Identification`)."""

    model: SensorModel
    sample_rate_hz: float

    @property
    def delay_s(self) -> float:
        """Pure delay in seconds (the model's delay term)."""
        return float(self.model.delay_s)

    @property
    def delay_samples(self) -> int:
        """Pure delay in samples of the base rate, ``N = round(delay_s * rate)``."""
        return to_samples(self.delay_s, self.sample_rate_hz)

    @property
    def group_delay_s(self) -> float:
        """Low-frequency group delay in seconds: pure delay plus the lag's own group delay."""
        return float(self.model.group_delay_s)

    @property
    def group_delay_samples(self) -> int:
        """Group delay in samples of the base rate."""
        return to_samples(self.group_delay_s, self.sample_rate_hz)

    @property
    def bandwidth_hz(self) -> float:
        """-3 dB frequency of the sensor's lag in Hz (inf when no lag was identified)."""
        return float(self.model.bandwidth_hz)


@dataclass(frozen=True)
class Identified:
    """The identification as a params file stores it: the sensor model and the other figures.

    The one type for an identification without its measurement: what ``identify -o`` writes
    as ``[identified]``, what :meth:`Identification.summary` and :meth:`Identification.from_dict`
    return and what the filters, ``tune`` and ``export`` read.

    Attributes
    ----------
    sensor : SensorModel
        The lag-plus-delay model; ``sensor.delay_s`` is the pure delay.
    figures : Mapping
        The other figures of the identification (the ``identify --json`` keys), kept for reports;
        read through the typed properties below.
    """

    sensor: SensorModel
    figures: Mapping[str, object] = field(default_factory=dict)

    @property
    def model(self) -> SensorModel:
        """The sensor model (same as ``sensor``)."""
        return self.sensor

    @property
    def sample_rate_hz(self) -> float:
        """Base rate of the log it came from (NaN when the table does not say)."""
        v = self.figures.get("sample_rate_hz")
        return float(v) if isinstance(v, (int, float)) else math.nan

    @property
    def quality(self) -> float:
        """0..1, see :attr:`Identification.quality` (NaN when unknown)."""
        v = self.figures.get("quality")
        return float(v) if isinstance(v, (int, float)) else math.nan

    @property
    def reference(self) -> str:
        """What the sensor was identified against (``encoder``, ``gyro`` or empty)."""
        return str(self.figures.get("reference", ""))

    @property
    def warnings(self) -> tuple[str, ...]:
        """The identification's warnings."""
        return tuple(self.figures.get("warnings") or ())

    @property
    def gyro_bias_dps(self) -> float | None:
        """The gyro bias in the sense of eq. 1 (None when unknown)."""
        v = self.figures.get("gyro_bias_dps")
        return float(v) if isinstance(v, (int, float)) else None

    @property
    def delay_s(self) -> float:
        """Pure delay in seconds."""
        return float(self.sensor.delay_s)

    @property
    def group_delay_s(self) -> float:
        """Group delay at low frequency in seconds (pure delay + the lag's own group delay)."""
        return float(self.sensor.group_delay_s)

    @property
    def bandwidth_hz(self) -> float:
        """-3 dB frequency of the sensor's lag in Hz (inf when no lag was identified)."""
        return float(self.sensor.bandwidth_hz)

    @property
    def gyro_lag_s(self) -> float:
        """The gyro's identified first-order lag in seconds (0 when unknown)."""
        v = self.figures.get("gyro_lag_s")
        return float(v) if isinstance(v, (int, float)) and math.isfinite(v) and v > 0 else 0.0

    @property
    def gyro_range_dps(self) -> float:
        """The gyro's identified clipping level in deg/s (inf when it never clipped)."""
        v = self.figures.get("gyro_saturation_dps")
        return float(v) if isinstance(v, (int, float)) and math.isfinite(v) and v > 0 else math.inf

    @property
    def gyro_scale(self) -> float:
        """What ``model`` divides the gyro by: the identified scale when 1 lies outside its 90 % interval,
        else 1 (also for files written before the scale was identified)."""
        f = self.figures
        try:
            g = GyroScale(float(f["gyro_scale"]), (float(f["gyro_scale_low"]), float(f["gyro_scale_high"])))
        except (KeyError, TypeError, ValueError):
            return 1.0
        return g.correction if math.isfinite(g.scale) and g.scale > 0 else 1.0

    def delay_samples(self, sample_rate_hz: float | None = None) -> int:
        """Pure delay N in samples of ``sample_rate_hz`` (default: the identified log's rate)."""
        return to_samples(self.delay_s, self.sample_rate_hz if sample_rate_hz is None else sample_rate_hz)

    def group_delay_samples(self, sample_rate_hz: float | None = None) -> int:
        """Group delay in samples of ``sample_rate_hz`` (what the delay-only filters compensate)."""
        return to_samples(self.group_delay_s, self.sample_rate_hz if sample_rate_hz is None else sample_rate_hz)

    def to_dict(self) -> dict:
        """The figures with the model's own delays and model (what :meth:`from_table` reads back)."""
        return {**dict(self.figures), "delay_s": self.delay_s, "group_delay_s": self.group_delay_s,
                "model": self.sensor.to_dict()}

    @classmethod
    def from_identification(cls, ident: "Identification") -> "Identified":
        """From an :class:`Identification` (same as ``ident.summary()``)."""
        return cls(sensor=ident.model, figures=ident.to_dict())

    @classmethod
    def from_table(cls, table: Mapping, where: str = "params") -> "Identified":
        """From the ``[identified]`` table of a params file or an ``identify --json`` object.

        ``where`` (the file) is named in errors.

        Raises
        ------
        ParamsError
            The table lacks a valid ``model`` / ``delay_s``, or a value is of the wrong type, not finite or
            outside its physical range (:func:`tiltlog.io.params_schema.check_identified`).
        """
        check_identified(table, where)
        try:
            model = dict(table["model"])
            model.setdefault("delay_s", table["delay_s"])
            sensor = SensorModel.from_dict(model)
        except (KeyError, TypeError, ValueError) as exc:
            raise ParamsError(f"{where}: [identified] table is incomplete or invalid ({exc}); "
                              "re-run `tiltlog identify -o`") from None
        values = [sensor.delay_s, *sensor.params().values()]
        if not all(math.isfinite(v) and v >= 0 for v in values):
            raise ParamsError(f"{where}: [identified.model] values must be finite and >= 0, got {sensor.to_dict()}")
        return cls(sensor=sensor, figures=dict(table))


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
        Identification and gyro warnings, one sentence each (the findings' sentences among them).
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
    findings: tuple[Finding, ...] = ()  # the typed ones among the warnings (the gyro's, the delay/lag split)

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
        f = with_code(self.findings, "sysid.delay_lag_split")
        return None if f is None else f.text

    def summary(self) -> Identified:
        """The figures a parameter file keeps."""
        return Identified.from_identification(self)

    def to_dict(self) -> dict:
        """The ``identify --json`` object (JSON-safe: unknown numbers are ``None``)."""
        scale = 1.0 if self.gyro_scale is None else self.gyro_scale.scale
        interval = (math.nan, math.nan) if self.gyro_scale is None else self.gyro_scale.interval
        d = {
            "sample_rate_hz": float(self.sample_rate_hz),
            "reference": self.reference,
            "delay_s": float(self.delay_s),
            "delay_samples": self.delay_samples,
            "group_delay_s": float(self.group_delay_s),
            "group_delay_samples": self.group_delay_samples,
            "bandwidth_hz": _finite_or_none(self.bandwidth_hz),
            "model": self.model.to_dict(),
            "gyro_bias_dps": _finite_or_none(self.gyro.bias_dps),
            "gyro_saturation_fraction": float(self.gyro.saturation_fraction),
            "quality": _finite_or_none(self.quality),
            "gyro_scale": _finite_or_none(scale),
            "gyro_scale_low": _finite_or_none(interval[0]),
            "gyro_scale_high": _finite_or_none(interval[1]),
            "gyro_scale_correction": float(GyroScale(scale, interval).correction),
            "warnings": list(self.warnings),
            "findings": findings_dicts(self.findings),
        }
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
    def from_dict(cls, d: Mapping) -> Identified:
        """Read a :meth:`to_dict` object (or a params.toml ``[identified]`` table) back as :class:`Identified`.

        Raises
        ------
        ParamsError
            A malformed table (see :meth:`Identified.from_table`).
        """
        return Identified.from_table(d)
