"""Time-domain refinement of the Bode fit: the tilt predicted from the encoder, sample by sample.

A Welch estimate of a short log has few segments, and a swing excites a narrow band, so the
frequency-domain fit can trade a lag against the pure delay: on a 60 s swing of a 0.16 Hz
first-order sensor (tau = 1 s, delay 0.11 s) it finds tau = 0.49 s and delay 0.19 s, and a
second-order 0.3 Hz sensor is taken for a moving average. The output error in the time domain
uses every sample, the transients of the pushes included:

    tilt[k] ~ g (model * encoder)[k] + c

with the model (lag, pure delay -- fractional -- and the dynamic-acceleration term) applied to the
encoder through its frequency response (FFT, with the preceding data, or the first value, as
history), ``g`` and ``c`` solved by linear least squares, and the model's parameters by bounded
nonlinear least squares (:func:`scipy.optimize.least_squares`) from each family's Bode fit. The
family the frequency domain chose stays, refined, unless another family's residual is clearly
lower (below 0.8 of it: a 0.3 Hz second-order sensor on a 60 s swing, taken for a moving average,
leaves 3.7x the residual of the second order). Small differences do not decide: every family
misses the same small effects (sampling, hold, quantisation, large angles), and a more flexible
one fits them a little better. Among clearly better families the lowest BIC wins, counting the
residuals' *effective* samples (``n / (1 + 2 sum rho_k)``, at most ``2 B T`` for an excited band
``B``). The fit runs decimated to 10x the sensor's (frequency-domain) bandwidth, at least 20 Hz.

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
from scipy import optimize, signal

from tiltlog.sysid.model import SensorModel
from tiltlog.sysid.signals import Prepared

__all__ = ["TimeDomainFit", "refine_in_time_domain", "MAX_SPAN_S"]

#: Longest stretch of the log the time-domain fit uses, s.
MAX_SPAN_S = 300.0
#: Residuals of the first seconds are left out (the sensor's state before the stretch is unknown).
_SETTLE_S = 2.0
#: History given to the model before the stretch, s (several lag time constants).
_HISTORY_S = 20.0
#: Another family replaces the frequency-domain choice only below this fraction of its residual.
_SWITCH_SSE_RATIO = 0.8
_LAG_KEYS = {"none": (), "first_order": ("tau_s",), "moving_average": ("window_s",), "second_order": ("f0_hz", "zeta")}
_BOUNDS = {"delay_s": (0.0, 5.0), "tau_s": (1e-3, 20.0), "window_s": (1e-3, 20.0), "f0_hz": (1e-3, 50.0),
           "zeta": (0.05, 3.0), "accel_s2": (0.0, 0.1)}
_MIN_SAMPLES = 200
#: Bound on the search's model evaluations per parameter (a wrong family's cost is rugged).
_MAX_NFEV_PER_PARAM = 40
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
        ``kind -> (SensorModel, sse_deg2, bic)`` for every family refined.
    rms_residual_deg : float
        RMS of the chosen model's residual, degrees.
    n_effective : float
        Effective number of independent residual samples the BIC counted.
    span_s : tuple of float
        Start and end (s from the log's start) of the stretch used.
    """

    model: SensorModel
    candidates: dict = field(default_factory=dict)
    rms_residual_deg: float = math.nan
    n_effective: float = math.nan
    span_s: tuple[float, float] = (math.nan, math.nan)


class _Predictor:
    """``(model * x)`` on the stretch, by FFT of the stretch with its history."""

    def __init__(self, x: np.ndarray, i0: int, i1: int, fs: float, hold_s: float = 0.0):
        nh = int(round(_HISTORY_S * fs))
        hist = x[max(0, i0 - nh):i0]
        pad = np.full(nh - hist.size, x[i0] if hist.size == 0 else hist[0])
        tail = np.full(nh, x[i1 - 1])      # and the last value after it (no jump at the end)
        xp = np.concatenate([pad, hist, x[i0:i1], tail])
        self.x0 = float(xp[0])
        self.start = nh
        self.n = i1 - i0
        self.nfft = 1 << int(math.ceil(math.log2(xp.size)))
        self.X = np.fft.rfft(xp - self.x0, self.nfft)
        self.f = np.fft.rfftfreq(self.nfft, 1.0 / fs)
        # a held tilt's extra smoothing (its mean delay, half a hold, is in the model's delay)
        self.hold = np.sinc(self.f * hold_s) if hold_s > 0 else 1.0

    def __call__(self, model: SensorModel) -> np.ndarray:
        y = np.fft.irfft(self.X * (model.response(self.f) * self.hold), self.nfft)
        return y[self.start:self.start + self.n] + self.x0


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


def _refine(kind: str, start: SensorModel, pred: _Predictor, y: np.ndarray, use: np.ndarray):
    keys = ("delay_s",) + _LAG_KEYS[kind] + ("accel_s2",)
    lo = np.array([_BOUNDS[k][0] for k in keys])
    hi = np.array([_BOUNDS[k][1] for k in keys])
    x0 = np.array([getattr(start, k) for k in keys], dtype=float)
    x0 = np.where(np.isfinite(x0), x0, 0.5 * (lo + hi))
    x0 = np.clip(x0, lo + 1e-6 * (hi - lo), hi - 1e-6 * (hi - lo))
    yu = y[use]

    def model_of(p) -> SensorModel:
        return SensorModel(kind, **{k: float(v) for k, v in zip(keys, p)})

    def resid(p) -> np.ndarray:
        yh = pred(model_of(p))[use]
        A = np.column_stack([yh, np.ones(yh.size)])
        c, *_ = np.linalg.lstsq(A, yu, rcond=None)
        return yu - A @ c

    res = optimize.least_squares(resid, x0, bounds=(lo, hi), x_scale="jac", max_nfev=_MAX_NFEV_PER_PARAM * len(keys))
    m = model_of(res.x)
    if m.accel_s2 < 1e-5:
        m = SensorModel(kind, **{k: getattr(m, k) for k in keys if k != "accel_s2"})
    return m, res.fun


def refine_in_time_domain(prep: Prepared, candidates: dict, chosen: str, band_hi_hz: float = math.inf,
                          hold_s: float = 0.0) -> TimeDomainFit | None:
    """Refine each family's Bode fit against the encoder in the time domain and choose again.

    Parameters
    ----------
    prep : Prepared
        The decimated log (:func:`tiltlog.sysid.signals.prepare`); needs an encoder.
    candidates : dict
        ``kind -> (SensorModel, ...)`` of the frequency-domain fit (its start values).
    chosen : str
        The family the frequency-domain fit chose: it stays, refined, unless another family's
        residual is below :data:`_SWITCH_SSE_RATIO` of its own (then the lowest BIC of those).
    band_hi_hz : float
        Upper edge of the band the motion excites (the Bode fit's): the residuals count as at most
        ``2 band_hi_hz T`` independent samples (noise above the band is no evidence about the lag).
    hold_s : float
        Update period of a held tilt (0: every sample new); its ``sinc`` magnitude is part of the
        predicted tilt, as in the Bode fit.

    Returns
    -------
    TimeDomainFit or None
        None without an encoder or with too short a log.
    """
    if prep.encoder_deg is None:
        return None
    bw = candidates[chosen][0].bandwidth_hz if chosen in candidates else math.inf
    top = min(bw if math.isfinite(bw) else band_hi_hz, band_hi_hz, prep.rate_hz)
    q = max(1, int(prep.rate_hz // max(_MIN_RATE_HZ, _RATE_PER_BANDWIDTH * top)))
    fs = prep.rate_hz / q
    x = np.asarray(prep.encoder_deg, dtype=float)
    y = np.asarray(prep.tilt_deg, dtype=float)
    if q > 1:  # one linear filter on both sides keeps the relation between them
        x, y = (signal.resample_poly(v, 1, q, padtype="line") for v in (x, y))
    i0, i1 = _span(x, fs)
    use = np.zeros(i1 - i0, dtype=bool)
    use[int(round(_SETTLE_S * fs)):] = True
    if np.count_nonzero(use) < _MIN_SAMPLES:
        return None
    pred = _Predictor(x, i0, i1, fs, hold_s)
    ys = y[i0:i1]
    fitted = {}
    for kind, cand in candidates.items():
        start = cand[0]
        if kind not in _LAG_KEYS:
            continue
        try:
            fitted[kind] = _refine(kind, start, pred, ys, use)
        except (ValueError, np.linalg.LinAlgError):  # a degenerate start (non-finite residuals): that family is out
            continue
    if not fitted:
        return None
    best_kind = min(fitted, key=lambda k: float(np.sum(fitted[k][1] ** 2)))
    n = np.count_nonzero(use)
    n_eff = min(_effective_n(fitted[best_kind][1]), 2.0 * band_hi_hz * n / fs)
    scored = {}
    for kind, (m, r) in fitted.items():
        sse = float(np.sum(r**2))
        k = len(m.params()) + 3 + int(m.accel_s2 > 0)          # lag, delay, gain, offset (, accel)
        degenerate = kind == "second_order" and m.zeta >= _BOUNDS["zeta"][1] * 0.99
        bic = n_eff * math.log(max(sse, 1e-300) / n) + k * math.log(n_eff)
        scored[kind] = (m, sse, math.inf if degenerate else bic)
    kind = chosen if chosen in scored else best_kind
    # another family only when it explains clearly more: small systematic differences between the
    # sensor and every model family (sampling, hold, quantisation, large angles) must not decide
    rivals = [k for k in scored if scored[k][1] < _SWITCH_SSE_RATIO * scored[kind][1] and math.isfinite(scored[k][2])]
    if rivals:
        kind = min(rivals, key=lambda k: scored[k][2])
    m, sse, _ = scored[kind]
    return TimeDomainFit(
        model=m, candidates=scored, rms_residual_deg=math.sqrt(sse / n), n_effective=n_eff,
        span_s=(i0 / fs, i1 / fs),
    )
