"""The output-error fit's core: the tilt predicted from the encoder through a sensor model.

``tilt[k] ~ g (model * encoder)[k] + c`` on each log's stretch (:class:`Stretch`), with the model
applied through its frequency response (:class:`_Predictor`), ``g, c`` per log by linear least
squares and the model's parameters by bounded nonlinear least squares (:func:`refine_params`).

The static gain ``g`` of a tilt sensor is 1 by construction (it reads the direction of gravity, in
the encoder's degrees); left free, a motion at one frequency (a swing) cannot tell a lag's
attenuation from a gain, and the pure delay / lag split drifts along that trade. So ``g`` has a
Gaussian prior ``N(1, GAIN_PRIOR_SD^2)``: a penalty row ``w (g - 1)`` per log with ``w^2 = RSS /
(n_eff GAIN_PRIOR_SD^2)`` (``n_eff``: the stretch's effective independent samples, ``2 band T``),
appended after the residuals of every log (:func:`residuals` with ``prior=True``, what the fit
minimises). Where the data pin ``g`` (a broadband motion) the prior moves it by a fraction of
its own uncertainty; where they do not, it decides.
Shared by the refinement (:mod:`tiltlog.sysid.refine`), the held-out family choice
(:mod:`tiltlog.sysid.holdout`) and the intervals (:mod:`tiltlog.sysid.intervals`), which sit above it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from tiltlog.sysid.model import SensorModel

__all__ = ["Stretch", "LAG_KEYS", "BOUNDS", "GAIN_PRIOR_SD", "model_of", "residuals", "refine_params",
           "gain_offset", "n_residuals"]

#: History given to the model before the stretch, s (several lag time constants).
_HISTORY_S = 20.0
LAG_KEYS = {"none": (), "first_order": ("tau_s",), "moving_average": ("window_s",), "second_order": ("f0_hz", "zeta")}
#: Bounds of each refined parameter.
BOUNDS = {"delay_s": (0.0, 5.0), "tau_s": (1e-3, 20.0), "window_s": (1e-3, 20.0), "f0_hz": (1e-3, 50.0),
           "zeta": (0.05, 3.0), "accel_s2": (0.0, 0.1)}
#: Bound on the search's model evaluations per parameter (a wrong family's cost is rugged).
_MAX_NFEV_PER_PARAM = 40
#: Standard deviation of the prior on the tilt's static gain ``g`` (mean 1); 0 switches the prior off.
GAIN_PRIOR_SD = 0.05

class _Predictor:
    """``(model * x)`` on the stretch, by FFT of the stretch with its history.

    The acceleration term is the accelerometer's tilt to first order in ``r / g``: ``atan2(g sin th +
    r th'', g cos th + r th'^2) ~ th + (r / g)(th'' cos th - th'^2 sin th)`` -- the tangential *and* the
    centripetal acceleration at the absolute angle ``th = x + offset_deg`` (for small angles and
    slow motion, ``th + (r / g) th''``, the model's ``1 - accel_s2 (2 pi f)^2``).
    """

    def __init__(self, x: np.ndarray, i0: int, i1: int, fs: float, hold_s: float = 0.0, offset_deg: float = 0.0):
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
        s = 2j * np.pi * self.f
        om = np.fft.irfft(self.X * s, self.nfft)                      # deg/s
        al = np.fft.irfft(self.X * s * s, self.nfft)                  # deg/s^2
        th = np.deg2rad(np.concatenate([xp, np.full(self.nfft - xp.size, xp[-1])]) + offset_deg)
        acc = al * np.cos(th) - np.deg2rad(om) * om * np.sin(th)     # deg/s^2
        self.A = np.fft.rfft(acc, self.nfft)
        # a held tilt's extra smoothing (its mean delay, half a hold, is in the model's delay)
        self.hold = np.sinc(self.f * hold_s) if hold_s > 0 else 1.0

    def __call__(self, model: SensorModel) -> np.ndarray:
        h = model.lag_response(self.f) * np.exp(-2j * np.pi * self.f * model.delay_s) * self.hold
        y = np.fft.irfft((self.X + model.accel_s2 * self.A) * h, self.nfft)
        return y[self.start:self.start + self.n] + self.x0


@dataclass(frozen=True, eq=False)
class Stretch:
    """One log's stretch for the time-domain fit: the predictor of its tilt, the tilt, the samples used."""

    pred: _Predictor
    y: np.ndarray
    use: np.ndarray
    fs: float
    n_eff: float = math.inf  # effective independent samples of ``use`` (the gain prior's weight; inf: no prior)


def _keys(kind: str) -> tuple[str, ...]:
    return ("delay_s",) + LAG_KEYS[kind] + ("accel_s2",)


def model_of(kind: str, p) -> SensorModel:
    """The model of family ``kind`` with the refined parameter vector ``p`` (:func:`_keys` order)."""
    return SensorModel(kind, **{k: float(v) for k, v in zip(_keys(kind), p)})


def gain_offset(yh: np.ndarray, st: Stretch, fm: np.ndarray) -> tuple[float, float, float]:
    """``(g, c, w)``: the tilt's gain and offset on the samples ``fm`` under the gain prior, and the prior row's weight.

    The least squares of ``y ~ g yh + c`` (plus the prior row ``w (g - 1)``) in closed form, on the
    centred samples: ``g = (Sxy + w^2) / (Sxx + w^2)``, ``c = mean(y) - g mean(yh)`` -- what a
    general solver gives, at a fifth of its cost (it runs at every evaluation of the fit).
    """
    x, y = yh[fm], st.y[fm]
    n = x.size
    xm, ym = float(x.mean()), float(y.mean())
    x = x - xm
    yc = y - ym
    sxx, sxy = float(np.dot(x, x)), float(np.dot(x, yc))
    g = sxy / sxx if sxx > 0 else 0.0
    n_eff = st.n_eff * n / max(int(np.count_nonzero(st.use)), 1)
    if not (GAIN_PRIOR_SD > 0 and math.isfinite(n_eff) and n_eff > 0):
        return g, ym - g * xm, 0.0
    r = yc - g * x
    w = math.sqrt(float(np.dot(r, r)) / n_eff) / GAIN_PRIOR_SD
    g = (sxy + w * w) / (sxx + w * w)
    return g, ym - g * xm, w


def n_residuals(stretches, masks=None) -> int:
    """How many data residuals :func:`residuals` returns before the prior rows."""
    return sum(int(np.count_nonzero(st.use if masks is None else m)) for st, m in
               zip(stretches, masks if masks is not None else [None] * len(stretches)))


def residuals(kind: str, p, stretches, fit_masks=None, eval_masks=None, prior: bool = False) -> np.ndarray:
    """Residuals of ``tilt - (g * model(encoder) + c)`` on ``eval_masks``, ``g, c`` per log fitted on ``fit_masks``.

    ``prior``: append the gain prior's rows ``w (g - 1)``, one per log (what the fit minimises).
    """
    m = model_of(kind, p)
    out, rows = [], []
    for i, st in enumerate(stretches):
        fm = st.use if fit_masks is None else fit_masks[i]
        em = fm if eval_masks is None else eval_masks[i]
        yh = st.pred(m)
        g, c, w = gain_offset(yh, st, fm)
        out.append(st.y[em] - (g * yh[em] + c))
        rows.append(w * (g - 1.0))
    if prior:
        out.append(np.array(rows))
    return np.concatenate(out)


def refine_params(kind: str, x0, stretches, fit_masks=None, max_nfev_per_param: int = _MAX_NFEV_PER_PARAM):
    """Bounded least squares of family ``kind`` from ``x0``; returns scipy's ``OptimizeResult``."""
    keys = _keys(kind)
    lo = np.array([BOUNDS[k][0] for k in keys])
    hi = np.array([BOUNDS[k][1] for k in keys])
    x0 = np.asarray(x0, dtype=float)
    x0 = np.where(np.isfinite(x0), x0, 0.5 * (lo + hi))
    x0 = np.clip(x0, lo + 1e-6 * (hi - lo), hi - 1e-6 * (hi - lo))
    return optimize.least_squares(lambda p: residuals(kind, p, stretches, fit_masks, prior=True), x0, bounds=(lo, hi),
                                  x_scale="jac", max_nfev=max_nfev_per_param * len(keys))
