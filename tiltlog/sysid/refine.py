"""Time-domain refinement of the Bode fit: the tilt predicted from the encoder, sample by sample.

A Welch estimate of a short log has few segments, and a swing excites a narrow band, so the
frequency-domain fit can trade a lag against the pure delay: on a 60 s swing of a 0.16 Hz
first-order sensor (tau = 1 s, delay 0.11 s) it finds tau = 0.49 s and delay 0.19 s, and a
second-order 0.3 Hz sensor is taken for a moving average. The output error in the time domain
uses every sample, the transients of the pushes included (and, given several logs of one rig, the
samples of all of them: one model, a gain and offset per log):

    tilt[k] ~ g (model * encoder)[k] + c

with the model (lag, pure delay -- fractional -- and the dynamic-acceleration term) applied to the
encoder through its frequency response (FFT, with the preceding data, or the first value, as
history), ``g`` and ``c`` solved by linear least squares, and the model's parameters by bounded
nonlinear least squares (:func:`scipy.optimize.least_squares`) from each family's Bode fit. The
family the frequency domain chose stays, refined, and the family is then chosen by how well each predicts *held-out* stretches
(:mod:`tiltlog.sysid.holdout`: blocked cross-validation in time), not by its in-sample fit: a
more flexible family always fits the same samples a little better (every family misses the same
small effects -- sampling, hold, quantisation, large angles), but only a right one predicts a
stretch it has not seen. The fit runs decimated to 10x the sensor's (frequency-domain)
bandwidth, at least 20 Hz. The chosen family's 90 % intervals come from the fit's Jacobian with
a covariance of the residuals' scores estimated over contiguous blocks (:mod:`tiltlog.sysid.intervals`).

Every family is refined alike. A moving average is where it matters least: its response's notches
already pin the window in the frequency domain, and on the tuning study's seven moving-average
rigs (60 s and 180 s logs) refining it lowered the tuned ``model``'s held-out error in 9 of the 14
cases and raised it in 5 (sum 2.58 vs 2.75 deg).

At most :data:`MAX_SPAN_S` of the log is used (the stretch where the encoder moves most): long
logs are already fitted well in the frequency domain, and this keeps the cost bounded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import signal

from tiltlog.sysid.holdout import HoldOut, choose_by_holdout, fold_masks
from tiltlog.sysid.intervals import Intervals, model_intervals, union
from tiltlog.sysid.model import SensorModel
from tiltlog.sysid.output_error import (BOUNDS, GAIN_PRIOR_SD, LAG_KEYS, Stretch, _keys, _Predictor, gain_offset,
                                        model_of, n_residuals, refine_params, residuals)
from tiltlog.sysid.signals import Prepared

__all__ = ["TimeDomainFit", "Stretch", "refine_in_time_domain", "MAX_SPAN_S", "LAG_KEYS", "BOUNDS"]

#: Longest stretch of the log the time-domain fit uses, s.
MAX_SPAN_S = 300.0
#: Residuals of the first seconds are left out (the sensor's state before the stretch is unknown):
#: at least this long, and :data:`_SETTLE_LAGS` times the slowest start model's lag group delay
#: (a 0.6 s first-order lag keeps 4 % of an unknown start after 2 s), at most a quarter of the stretch.
_SETTLE_S = 2.0
_SETTLE_LAGS = 5.0
_MIN_SAMPLES = 100
#: The fit runs at a rate of at least this, and at least this many times the sensor's bandwidth.
_MIN_RATE_HZ = 20.0
_RATE_PER_BANDWIDTH = 10.0


@dataclass(frozen=True)
class TimeDomainFit:
    """The refined model and what chose it.

    Attributes
    ----------
    model : SensorModel
        The chosen family's refined model.
    candidates : dict
        ``kind -> (SensorModel, sse_deg2, held_out_sse_deg2)`` for every family refined.
    rms_residual_deg : float
        RMS of the chosen model's residual, degrees.
    n_effective : float
        Effective number of independent residual samples.
    span_s : tuple of float
        Start and end (s from the log's start) of the stretch used (the first log's).
    holdout : HoldOut or None
        The held-out comparison of the families that chose the model.
    intervals : Intervals or None
        90 % intervals of the chosen model's figures.
    stretches : tuple of Stretch
        The stretches the fit used (not compared, not printed): what scores another model on the same
        held-out blocks (:func:`tiltlog.sysid.holdout.held_out_sse`).
    """

    model: SensorModel
    candidates: dict = field(default_factory=dict)
    rms_residual_deg: float = math.nan
    n_effective: float = math.nan
    span_s: tuple[float, float] = (math.nan, math.nan)
    holdout: HoldOut | None = None
    intervals: Intervals | None = None
    stretches: tuple = field(default=(), repr=False, compare=False)


def _span(x: np.ndarray, fs: float) -> tuple[int, int]:
    """The stretch of at most :data:`MAX_SPAN_S` where ``x`` moves most."""
    n = x.size
    w = int(MAX_SPAN_S * fs)
    if n <= w:
        return 0, n
    energy = np.concatenate([[0.0], np.cumsum(np.diff(x) ** 2)])
    i0 = int(np.argmax(energy[w:] - energy[:-w]))
    return i0, i0 + w


def _effective_n(r: np.ndarray) -> float:
    """``n / (1 + 2 sum rho_k)`` over the initial positive autocorrelations of ``r``."""
    n = r.size
    r = r - r.mean()
    nfft = 1 << int(math.ceil(math.log2(2 * n)))
    R = np.fft.irfft(np.abs(np.fft.rfft(r, nfft)) ** 2, nfft)[:n]
    if R[0] <= 0:
        return float(n)
    rho = R / R[0]
    neg = np.flatnonzero(rho[1:] <= 0)
    k = int(neg[0]) + 1 if neg.size else n
    return float(n / max(1.0, 1.0 + 2.0 * rho[1:k].sum()))


def _clean(m: SensorModel) -> SensorModel:
    if m.accel_s2 < 1e-5:
        return SensorModel(m.kind, **{k: getattr(m, k) for k in _keys(m.kind) if k != "accel_s2"})
    return m


def _as_family(kind: str, m: SensorModel) -> SensorModel | None:
    """A start of family ``kind`` with ``m``'s bandwidth and group delay (None if ``m`` has no lag to match)."""
    gd, bw = m.group_delay_s, m.bandwidth_hz
    if kind == "none":
        return SensorModel("none", delay_s=gd, accel_s2=m.accel_s2)
    if not math.isfinite(bw) or bw <= 0:
        return None
    if kind == "first_order":
        tau = 1.0 / (2 * math.pi * bw)
        return SensorModel(kind, delay_s=max(gd - tau, 0.0), tau_s=tau, accel_s2=m.accel_s2)
    if kind == "moving_average":
        w = 0.4429462 / bw
        return SensorModel(kind, delay_s=max(gd - w / 2, 0.0), window_s=w, accel_s2=m.accel_s2)
    f0, z = bw, 1.0 / math.sqrt(2.0)              # a Butterworth pair has its -3 dB point at f0
    return SensorModel(kind, delay_s=max(gd - z / (math.pi * f0), 0.0), f0_hz=f0, zeta=z, accel_s2=m.accel_s2)


def _cross_start(fitted: dict, stretches) -> None:
    """Second pass: restart each family from every other's refined model, converted, where that start is
    already better than the family's own optimum (a wrong basin); keep what improves. In place."""
    for kind in list(fitted):
        for other, res_o in list(fitted.items()):
            if other == kind:
                continue
            m = _as_family(kind, _clean(model_of(other, res_o.x)))
            if m is None:
                continue
            x = np.array([getattr(m, k) for k in _keys(kind)], dtype=float)
            try:
                if float(np.sum(residuals(kind, x, stretches, prior=True) ** 2)) >= 2.0 * fitted[kind].cost:
                    continue
                res = refine_params(kind, x, stretches)
            except (ValueError, np.linalg.LinAlgError):
                continue
            if res.cost < fitted[kind].cost:
                fitted[kind] = res


def _dominant_hz(stretches) -> float:
    """The frequency where the first stretch's encoder has most rate (its motion's main frequency)."""
    st = stretches[0]
    p = np.abs(st.pred.X * st.pred.f) ** 2
    return float(st.pred.f[int(np.argmax(p))])


def _unit_gain_start(kind: str, m: SensorModel, g: float, f_hz: float) -> SensorModel | None:
    """A model of family ``kind`` that, with gain 1, has ``g m``'s response at ``f_hz`` (magnitude and phase).

    The start that the gain prior asks for: where a motion at one frequency let the fit trade the
    lag's attenuation for a gain ``g != 1``, the same attenuation put into the lag (and the phase
    kept by the pure delay).
    """
    w = 2 * math.pi * f_hz
    a = abs(g) * float(np.abs(m.lag_response(np.array([f_hz]))[0]))
    if not (0.05 < a < 0.999) or not (f_hz > 0):
        return None
    if kind == "first_order":
        new = SensorModel(kind, delay_s=0.0, tau_s=math.sqrt(1.0 / a**2 - 1.0) / w, accel_s2=m.accel_s2)
    elif kind == "second_order":
        new = SensorModel(kind, delay_s=0.0, f0_hz=f_hz / (1.0 / a**2 - 1.0) ** 0.25, zeta=1 / math.sqrt(2.0),
                          accel_s2=m.accel_s2)
    elif kind == "moving_average":      # |sinc(f W)| = a on the main lobe (W < 1 / f)
        from scipy.optimize import brentq

        new = SensorModel(kind, delay_s=0.0, window_s=brentq(lambda x: np.sinc(x) - a, 1e-9, 1.0 - 1e-9) / f_hz,
                          accel_s2=m.accel_s2)
    else:
        return None
    ph_old = float(np.angle(m.lag_response(np.array([f_hz]))[0]))
    ph_new = float(np.angle(new.lag_response(np.array([f_hz]))[0]))
    delay = m.delay_s + (ph_new - ph_old) / w
    if delay < 0:
        return None
    return SensorModel(kind, **{**{k: getattr(new, k) for k in _keys(kind)}, "delay_s": delay})


def _unit_gain_restart(fitted: dict, stretches) -> None:
    """Restart each family whose fit leans on a gain far from 1 from :func:`_unit_gain_start`; keep what
    lowers the cost (the gain prior's included). In place."""
    if not (GAIN_PRIOR_SD > 0):
        return
    f_d = _dominant_hz(stretches)
    for kind in list(fitted):
        m = model_of(kind, fitted[kind].x)
        st = stretches[0]
        g, _, _ = gain_offset(st.pred(m), st, st.use)
        if abs(g - 1.0) <= 2 * GAIN_PRIOR_SD:
            continue
        start = _unit_gain_start(kind, m, g, f_d)
        if start is None:
            continue
        try:
            res = refine_params(kind, [getattr(start, k) for k in _keys(kind)], stretches)
        except (ValueError, np.linalg.LinAlgError):
            continue
        if res.cost < fitted[kind].cost:
            fitted[kind] = res


def _stretch(prep: Prepared, top_hz: float, hold_s: float,
             settle_s: float = _SETTLE_S, band_hi_hz: float = math.inf) -> tuple[Stretch, tuple[float, float]] | None:
    q = max(1, int(prep.rate_hz // max(_MIN_RATE_HZ, _RATE_PER_BANDWIDTH * top_hz)))
    fs = prep.rate_hz / q
    x = np.asarray(prep.encoder_deg, dtype=float)
    y = np.asarray(prep.tilt_deg, dtype=float)
    if q > 1:  # one linear filter on both sides keeps the relation between them
        x, y = (signal.resample_poly(v, 1, q, padtype="line") for v in (x, y))
    i0, i1 = _span(x, fs)
    use = np.zeros(i1 - i0, dtype=bool)
    use[int(round(min(settle_s, 0.25 * (i1 - i0) / fs) * fs)):] = True
    if np.count_nonzero(use) < _MIN_SAMPLES:
        return None
    offset = float(np.median(y[i0:i1] - x[i0:i1]))     # the encoder's zero against gravity (the tilt's)
    n_used = int(np.count_nonzero(use))
    n_eff = min(float(n_used), 2.0 * band_hi_hz * n_used / fs)   # the gain prior's weight (output_error)
    return Stretch(_Predictor(x, i0, i1, fs, hold_s, offset), y[i0:i1], use, fs, n_eff), (i0 / fs, i1 / fs)


def refine_in_time_domain(prep: Prepared | list, candidates: dict, chosen: str, band_hi_hz: float = math.inf,
                          hold_s: float | list = 0.0) -> TimeDomainFit | None:
    """Refine each family's Bode fit against the encoder in the time domain and choose by held-out prediction.

    Parameters
    ----------
    prep : Prepared or list of Prepared
        The decimated log (:func:`tiltlog.sysid.signals.prepare`), or several logs of one rig
        (fitted jointly: one model, a gain and an offset per log); each needs an encoder.
    candidates : dict
        ``kind -> (SensorModel, ...)`` of the frequency-domain fit (its start values).
    chosen : str
        The family the frequency-domain fit chose (the start of the comparison's tie-break).
    band_hi_hz : float
        Upper edge of the band the motion excites (the Bode fit's): the residuals count as at most
        ``2 band_hi_hz T`` independent samples (noise above the band is no evidence about the lag).
    hold_s : float or list of float
        Update period of a held tilt (0: every sample new), per log; its ``sinc`` magnitude is part
        of the predicted tilt, as in the Bode fit.

    Returns
    -------
    TimeDomainFit or None
        None without an encoder or with too short a log.
    """
    preps = list(prep) if isinstance(prep, (list, tuple)) else [prep]
    holds = list(hold_s) if isinstance(hold_s, (list, tuple)) else [hold_s] * len(preps)
    if any(p.encoder_deg is None for p in preps):
        return None
    bw = candidates[chosen][0].bandwidth_hz if chosen in candidates else math.inf
    stretches, span = [], None
    lag_gd = max((c[0].lag_group_delay_s for c in candidates.values() if math.isfinite(c[0].lag_group_delay_s)),
                 default=0.0)
    settle = max(_SETTLE_S, _SETTLE_LAGS * min(lag_gd, 2.0))
    for p, h in zip(preps, holds):
        top = min(bw if math.isfinite(bw) else band_hi_hz, band_hi_hz, p.rate_hz)
        made = _stretch(p, top, h, settle, band_hi_hz)
        if made is not None:
            stretches.append(made[0])
            span = made[1] if span is None else span
    if not stretches:
        return None
    fitted = {}
    for kind, cand in candidates.items():
        if kind not in LAG_KEYS:
            continue
        try:
            res = refine_params(kind, [getattr(cand[0], k) for k in _keys(kind)], stretches)
        except (ValueError, np.linalg.LinAlgError):  # a degenerate start (non-finite residuals): that family is out
            continue
        if kind == "second_order" and res.x[_keys(kind).index("zeta")] >= BOUNDS["zeta"][1] * 0.99:
            continue                     # a second order at the damping bound is a first order with a far pole
        fitted[kind] = res
    if not fitted:
        return None
    _unit_gain_restart(fitted, stretches)
    _cross_start(fitted, stretches)
    n = n_residuals(stretches)
    best_kind = min(fitted, key=lambda k: float(np.sum(fitted[k].fun ** 2)))
    dur = sum(int(np.count_nonzero(st.use)) / st.fs for st in stretches)
    n_eff = min(_effective_n(fitted[best_kind].fun[:n]), 2.0 * band_hi_hz * dur)
    holdout = choose_by_holdout(fitted, stretches, fold_masks(stretches), chosen)
    kind = holdout.chosen
    res = fitted[kind]
    m = _clean(model_of(kind, res.x))
    scored = {k: (_clean(model_of(k, r.x)), float(np.sum(r.fun[:n] ** 2)), holdout.sse.get(k, math.nan))
              for k, r in fitted.items()}
    sse = float(np.sum(res.fun[:n] ** 2))      # the data's residuals (the gain prior's rows follow them)
    floor = 0.5 * max(max(holds), 1.0 / min(p.rate_hz for p in preps))
    intervals = model_intervals(kind, res, stretches, _keys(kind), BOUNDS, delay_floor_s=floor)
    for other in holdout.plausible:      # families that predict (nearly) as well: their split is as plausible
        if other != kind:
            intervals = union(intervals, model_intervals(other, fitted[other], stretches, _keys(other), BOUNDS,
                                                         delay_floor_s=floor))
    return TimeDomainFit(
        model=m, candidates=scored, rms_residual_deg=math.sqrt(sse / n), n_effective=n_eff,
        span_s=span, holdout=holdout, intervals=intervals, stretches=tuple(stretches),
    )
