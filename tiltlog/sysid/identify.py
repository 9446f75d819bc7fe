"""``identify``: the tilt sensor's delay and frequency characteristic, and the gyro's sanity, from a log.

Pipeline (each step its own module):

1. :func:`~tiltlog.sysid.signals.prepare` -- decimate to ~100 Hz with one linear-phase
   filter for all channels (lossless for the band), find gyro saturation.
2. :func:`~tiltlog.sysid.delay.estimate_delay` -- correlation delay of the tilt rate
   against the reference rate (encoder, else gyro).
3. :func:`~tiltlog.sysid.frequency.measure_response` -- Welch H1 and coherence.
4. :func:`~tiltlog.sysid.fit.fit_sensor_model` -- "lag + pure delay" families, chosen by BIC.
5. :func:`~tiltlog.sysid.refine.refine_in_time_domain` -- against an encoder, the families'
   parameters refined on the tilt predicted sample by sample (short logs, narrow-band motion),
   the family chosen by held-out prediction (:mod:`~tiltlog.sysid.holdout`), 90 % intervals
   (:mod:`~tiltlog.sysid.intervals`); the excited band and whether it separates pure delay and
   lag (:mod:`~tiltlog.sysid.band`).
6. :func:`~tiltlog.sysid.gyro.check_gyro` -- bias, saturation, sign, unit.
7. :func:`~tiltlog.sysid.gyro_lag.estimate_gyro_lag` -- the gyro's own first-order lag
   against the encoder (``gyro_lag_s``; the ``model`` filter compensates it).
8. :func:`~tiltlog.sysid.gyro_scale.estimate_gyro_scale` -- the gyro's scale against the
   encoder, with its interval (``model`` divides it out when 1 lies outside the interval).

Several logs of one rig (``identify([a, b, ...])``, each with an encoder) get one sensor model:
each log's Bode fit is measured, the one with the most significant bins gives the start values,
and the time-domain refinement runs over all of them jointly (a gain and an offset per log);
gyro lag (from the log whose spectrum used most bins) and gyro scale (one slope) are pooled too. Bias, saturation and the
correlation delay are the first log's (they are each log's own).

Two delays, never to be confused: ``delay_s`` is the model's *pure* delay (what the
delay-compensating filters need as N); ``group_delay_s`` is pure delay plus the lag's own
low-frequency group delay (what a plain cross-correlation of angles sees). A held tilt's
~half update period belongs to the pure delay (it is what the sensor as logged does).
The result types live in :mod:`tiltlog.sysid.identification`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tiltlog.errors import NotIdentifiable
from tiltlog.findings import Finding, texts
from tiltlog.log import Log
from tiltlog.sysid.band import excited_band, separation_warning
from tiltlog.sysid.channels import check_channels, combine, tilt_gain_finding
from tiltlog.sysid.delay import DelayEstimate, estimate_delay
from tiltlog.sysid.fit import BodeFit, fit_sensor_model, select_band, significant_coherence
from tiltlog.sysid.frequency import FrequencyResponse, default_segment_s, measure_response
from tiltlog.sysid.gyro import GyroCheck, check_gyro, gyro_unit
from tiltlog.sysid.gyro_lag import estimate_gyro_lag
from tiltlog.sysid.gyro_scale import estimate_gyro_scale
from tiltlog.sysid.identification import Identification, Identified
from tiltlog.sysid.refine import TimeDomainFit, refine_in_time_domain
from tiltlog.sysid.signals import prepare

__all__ = [
    "DelayEstimate",
    "FrequencyResponse",
    "BodeFit",
    "GyroCheck",
    "Identification",
    "Identified",
    "identify",
    "MIN_DURATION_S",
]

#: Shortest log identify accepts (five half-overlapping Welch segments of a third of it; wider intervals).
MIN_DURATION_S = 10.0
_MIN_QUALITY = 0.2
_MIN_SEGMENT_S = 8.0
#: Fewest significant bins whose Bode fit may start a time-domain fit (against an encoder).
_MIN_BINS_FOR_TIME_DOMAIN = 3


def _check_inputs(log: Log) -> None:
    if log.duration_s < MIN_DURATION_S:
        raise NotIdentifiable(
            f"log too short to identify the tilt sensor: {log.duration_s:.1f} s, need at least {MIN_DURATION_S:.0f} s"
        )
    chans = {"tilt": log.tilt_deg, "gyro": log.gyro_dps}
    if log.encoder_deg is not None:
        chans["encoder"] = log.encoder_deg
    for name, a in chans.items():
        if not np.all(np.isfinite(a)):
            raise NotIdentifiable(f"the {name} channel holds non-finite values; clean the log first")
    if np.ptp(log.tilt_deg) == 0:
        raise NotIdentifiable(f"the tilt is constant ({log.tilt_deg[0]:g} deg): nothing excites the sensor")
    ref = "encoder" if log.encoder_deg is not None else "gyro"
    if np.ptp(chans[ref]) == 0:
        raise NotIdentifiable(f"the {ref} is constant: the log holds no motion to identify against")


def _fit_warnings(fit: BodeFit, reference: str, correlation_delay_s: float,
                  refined: TimeDomainFit | None = None) -> list[str]:
    out = []
    m, hi = (fit.model if refined is None else refined.model), fit.band_hz[1]
    if m.kind == "none":
        out.append(f"no lag seen up to {hi:.3g} Hz: the sensor's bandwidth is above the excited band (unknown)")
    elif m.bandwidth_hz > hi:
        out.append(
            f"the -3 dB point ({m.bandwidth_hz:.3g} Hz) lies above the excited band (up to {hi:.3g} Hz): extrapolated"
        )
    # the tilt's sign, unit and gain against the encoder are findings (tiltlog.sysid.channels)
    return out


def _measure(prep, reference: str, delay: DelayEstimate, segment_s: float) -> FrequencyResponse:
    """Welch H1; against a saturated gyro, shorter segments (down to 8 s) fit between the clipped stretches."""
    shift = max(delay.delay_s, 0.0)
    while True:
        try:
            return measure_response(prep, reference, shift_s=shift, segment_s=segment_s)
        except NotIdentifiable:
            if not prep.gyro_bad.any() or segment_s / 2 < _MIN_SEGMENT_S:
                raise
            segment_s /= 2


@dataclass(frozen=True, eq=False)
class _FrequencyStage:
    """One log's steps before the time-domain fit."""

    prep: object
    reference: str
    delay: DelayEstimate
    fit: BodeFit | None
    hold_s: float
    warnings: tuple[str, ...]
    narrow: NotIdentifiable | None   # the Bode fit had too little band: start values only

    @property
    def n_significant(self) -> int:
        if self.fit is None or self.fit.used is None:
            return 0
        strict = significant_coherence(self.fit.response.n_segments)
        return int(np.count_nonzero(self.fit.used & (self.fit.response.coherence >= strict)))


def _frequency_stage(log: Log, segment_s: float | None) -> _FrequencyStage:
    _check_inputs(log)
    prep = prepare(log)
    reference = "encoder" if log.has_encoder else "gyro"
    delay = estimate_delay(prep, reference, log.sample_rate_hz)
    if delay.quality < _MIN_QUALITY:
        raise NotIdentifiable(
            f"the tilt hardly follows the {reference} (peak correlation {delay.quality:.2f} < {_MIN_QUALITY}): "
            f"too little motion, or the wrong channels"
        )
    warnings: list[str] = []
    seg = default_segment_s(log.duration_s) if segment_s is None else float(segment_s)
    hold_s = 1.0 / prep.tilt_update_hz if prep.tilt_update_hz < 0.9 * log.sample_rate_hz else 0.0
    fit, narrow = None, None
    try:
        resp = _measure(prep, reference, delay, seg)
        used = select_band(resp, prep.tilt_update_hz, seg)
        try:
            fit = fit_sensor_model(resp, used, hold_s=hold_s, delay_guess_s=delay.delay_s)
        except NotIdentifiable as exc:
            if reference != "encoder":
                raise
            # a short or slow log: the few coherent bins give start values, the time domain decides
            fit = fit_sensor_model(resp, used, hold_s=hold_s, delay_guess_s=delay.delay_s,
                                   min_bins=_MIN_BINS_FOR_TIME_DOMAIN)
            narrow = exc
    except NotIdentifiable as exc:
        if reference == "encoder" or prep.saturation_fraction == 0.0:
            raise
        warnings.append(
            f"no frequency response against the saturated gyro ({exc}); the model is a pure delay equal to "
            f"the correlation delay, bandwidth unknown"
        )
    return _FrequencyStage(prep, reference, delay, fit, hold_s, tuple(warnings), narrow)


def _union(bands) -> tuple[float, float] | None:
    bands = [b for b in bands if b is not None]
    return (min(b[0] for b in bands), max(b[1] for b in bands)) if bands else None


def identify(logs: Log | Sequence[Log], segment_s: float | None = None) -> Identification:
    """Identify the tilt sensor's delay and frequency characteristic and check the gyro.

    Parameters
    ----------
    logs : Log or sequence of Log
        The log; the encoder is the reference when present, else the gyro. Several logs of one
        rig (each with an encoder) are fitted jointly: one sensor model for all of them (a slow
        run and a fast run together excite the whole band).
    segment_s : float or None
        Welch segment length in seconds (default: a fifth of the log, 10-120 s; a third of a
        log shorter than 30 s).

    Returns
    -------
    Identification

    Raises
    ------
    NotIdentifiable
        When a log is too short (under 10 s), a channel is constant, the tilt does not follow the
        reference, or the motion excites too little band -- the message says which.
    """
    seq = [logs] if isinstance(logs, Log) else list(logs)
    if not seq:
        raise NotIdentifiable("no log to identify")
    if len(seq) > 1 and not all(lg.has_encoder for lg in seq):
        raise NotIdentifiable("identifying several logs together needs an encoder in every one")
    channel = check_channels(seq[0]) if seq[0].has_encoder else ()
    try:
        stages = [_frequency_stage(lg, segment_s) for lg in seq]
    except NotIdentifiable as exc:
        stop = [f for f in channel if f.blocks]
        if stop:  # what the data says is wrong with the channels, and its fix
            raise NotIdentifiable(f"{exc}; {stop[0].text}") from None
        raise
    first = stages[0]
    reference = first.reference
    fitted = [st for st in stages if st.fit is not None]
    primary = max(fitted, key=lambda st: st.n_significant) if fitted else first
    fit = primary.fit
    warnings: list[str] = []
    for k, st in enumerate(stages):
        warnings.extend(st.warnings if len(stages) == 1 else [f"log {k + 1}: {w}" for w in st.warnings])
    refined = None
    if fit is not None and reference == "encoder":
        refined = refine_in_time_domain([st.prep for st in stages], fit.candidates, fit.model.kind,
                                        band_hi_hz=max(st.fit.band_hz[1] for st in fitted),
                                        hold_s=[st.hold_s for st in stages])
    if refined is None and primary.narrow is not None:
        raise primary.narrow
    band = _union(excited_band(st.fit) for st in fitted)
    if fit is not None:
        warnings.extend(_fit_warnings(fit, reference, first.delay.delay_s, refined))
        if primary.narrow is not None:
            warnings.append(f"{primary.narrow}: the Bode fit gave start values only; the time-domain fit against "
                            f"the encoder decided (see the intervals)")
    found: list[Finding] = []
    if first.delay.delay_s < 0:
        found.append(Finding("tilt.leads", "warn", "tilt",
                             f"the tilt leads the {reference} by {-first.delay.delay_s * 1e3:.1f} ms: the {reference} "
                             "lags (check its timestamps); the pure delay is held at 0"))
    if refined is not None:
        w = separation_warning(refined, band)
        if w:
            found.append(Finding("sysid.delay_lag_split", "warn", "tilt", w))
        gain = tilt_gain_finding(refined, fit.gain if fit is not None else math.nan)
        if gain is not None:
            found.append(gain)
    gyro_lag = scale = None
    if reference == "encoder":
        lags = [estimate_gyro_lag(st.prep) for st in stages]
        gyro_lag = max(lags, key=lambda g: (math.isfinite(g.lag_s), g.n_bins))
        scale = estimate_gyro_scale(seq, gyro_lag.lag_s)
    gyro = check_gyro(
        first.prep, tilt_gain=None if (fit is None or reference == "encoder") else fit.gain, tilt_sign=first.delay.sign,
        scale=scale, unit=gyro_unit(seq[0]),
    )
    findings = combine(channel, gyro.findings, *found)
    return Identification(
        sample_rate_hz=float(seq[0].sample_rate_hz),
        delay=first.delay,
        fit=fit,
        gyro=gyro,
        warnings=tuple(warnings) + texts(findings),
        findings=findings,
        reference=reference,
        gyro_lag=gyro_lag,
        refined=refined,
        gyro_scale=scale,
        excited_band_hz=band,
        n_logs=len(seq),
    )
