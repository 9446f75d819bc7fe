"""Fit "lag plus pure delay" models to a measured frequency response, and choose the family.

For each family (:data:`FIT_KINDS`) the complex response
``g * (1 - a (2 pi f)^2) * lag(f) * exp(-2j pi f D)`` is fitted (``a = r / g >= 0``: the
accelerometer's distance from the pivot makes it see the tangential acceleration, a zero-phase
term that otherwise masquerades as a faster, lower-gain lag on fast motion) to the measured ``H`` -- magnitude and phase together, as one complex residual
``(H - model) / sigma`` (so the wrapping of a delay's phase never enters) -- by
:func:`scipy.optimize.least_squares`. ``sigma`` is the H1 estimate's standard error per
bin (coherence-weighted) with a 1 % floor for model error. ``g`` is a free real gain
(tilt and reference need not agree in scale, or even sign; it is reported, not hidden).

Welch's H1 is not the response itself but (for a smooth input spectrum) the response
smoothed along frequency by the Hann window's kernel ``|W(nu)|^2`` -- in time, the impulse
response weighted by the window's autocorrelation, which shortens a long lag's tail and
biases a sluggish sensor's time constant low by ~``4 c tau^2 / T^2`` (several % for
``tau = 1 s``, ``T = 20 s``). The least-squares fit therefore compares the measurement
with the *smoothed* model (the pre-shift of :func:`measure_response` undone around it).

Start values come from a dense grid over the lag parameters and the delay, evaluated in
one matrix product per family with the gain solved in closed form; the least-squares
fit then refines the best grid point, so there is no dependence on a lucky start.

The family is chosen by a BIC on the residual sum of squares,
``n ln(RSS / n) + k ln n`` (n real residuals, k parameters including gain and delay; each
family is fitted with and without the acceleration term, which must earn its own penalty); the
simplest family within 6 (strong evidence) of the lowest BIC wins.
A second order whose damping reaches ``zeta >= 3`` is not eligible: its poles are then
more than 30x apart, i.e. it is a first order with a second pole outside the band (the
two families are nested in that limit, and noise would decide between them).

A held tilt (updates slower than the log's base rate) is a zero-order hold: a known
``exp(-j pi f T) sinc(f T)``. Its delay is part of the sensor's delay as the log shows
it (it is what the user's sensor really does), so only its magnitude ``sinc(f T)`` is
put into the fitted curve; the fitted ``delay_s`` includes the hold's ~``T / 2``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from tiltlog.errors import NotIdentifiable
from tiltlog.sysid.frequency import FrequencyResponse
from tiltlog.sysid.model import SensorModel

__all__ = ["FIT_KINDS", "BodeFit", "select_band", "significant_coherence", "fit_sensor_model"]

#: Families tried, in order of preference when scores tie.
FIT_KINDS = ("none", "first_order", "moving_average", "second_order")

_MIN_BINS = 8
_MIN_COHERENCE = 0.2
_MODEL_ERROR = 0.01
_MAX_ZETA = 3.0
#: Upper bound of the acceleration term r / g, s^2 (an accelerometer up to ~1 m from the pivot).
_MAX_ACCEL_S2 = 0.1
_ZETAS = np.array([0.15, 0.25, 0.35, 0.5, 0.6, 0.7, 0.85, 1.0, 1.3, 1.8, 2.5, 3.5])


@dataclass(frozen=True, eq=False)
class BodeFit:
    """The chosen sensor model fitted to a measured frequency response.

    Attributes
    ----------
    model : SensorModel
        The chosen model (``delay_s`` is its pure delay).
    response : FrequencyResponse
        The measurement it was fitted to.
    band_hz : tuple of float
        Lowest and highest frequency used by the fit.
    cost : float
        Weighted residual sum of squares of the chosen model.
    candidates : dict
        ``kind -> (SensorModel, cost, score)`` for every family tried; lowest score wins.
    gain : float
        Fitted gain of the chosen model (tilt / reference; 1 for a consistent log).
    hold_s : float
        Update period of a held tilt whose ``sinc`` magnitude is part of the fitted curve (0: none).
    used : numpy.ndarray
        Boolean mask over ``response.f_hz`` of the bins used.
    """

    model: SensorModel
    response: FrequencyResponse
    band_hz: tuple[float, float]
    cost: float
    candidates: dict = field(default_factory=dict)
    gain: float = 1.0
    hold_s: float = 0.0
    used: np.ndarray | None = None

    def predicted(self, f_hz: np.ndarray, model: SensorModel | None = None) -> np.ndarray:
        """The fitted curve (gain, model and the hold's magnitude) at ``f_hz``, complex."""
        m = self.model if model is None else model
        f = np.asarray(f_hz, dtype=float)
        return self.gain * m.response(f) * _hold_gain(f, self.hold_s)


def _hold_gain(f_hz: np.ndarray, hold_s: float) -> np.ndarray:
    return np.sinc(f_hz * hold_s) if hold_s > 0 else np.ones_like(f_hz)


def significant_coherence(n_segments: int, false_alarm: float = 1e-3) -> float:
    """Coherence that unrelated signals exceed with probability ``false_alarm`` (``1 - p^(1/(n-1))``)."""
    n = max(int(n_segments), 2)
    return float(max(_MIN_COHERENCE, 1.0 - false_alarm ** (1.0 / (n - 1))))


def select_band(resp: FrequencyResponse, tilt_update_hz: float, segment_s: float) -> np.ndarray:
    """Bins the fit uses: coherent, above the lowest resolved bins, below the tilt's Nyquist.

    Returns
    -------
    numpy.ndarray
        Boolean mask over ``resp.f_hz``.
    """
    f = resp.f_hz
    f_cap = min(0.4 * resp.rate_hz, 0.45 * tilt_update_hz)
    min_coh = max(_MIN_COHERENCE, 2.0 / max(resp.n_segments, 1))  # noise alone reaches ~1/n_segments
    return (f >= 1.5 / segment_s) & (f <= f_cap) & (resp.coherence >= min_coh) & np.isfinite(resp.sigma)


# --- the families: lag parameters in log space, then delay and gain -------------------------

def _lag(kind: str, p: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Lag responses for parameter rows ``p`` (shape (P, n_lag)) at ``f``: shape (P, F)."""
    s = 2j * np.pi * f[None, :]
    if kind == "none":
        return np.ones((p.shape[0], f.size), dtype=complex)
    if kind == "first_order":
        return 1.0 / (1.0 + s * np.exp(p[:, :1]))
    if kind == "second_order":
        w0 = 2 * np.pi * np.exp(p[:, :1])
        z = np.exp(p[:, 1:2])
        return w0**2 / (s**2 + 2 * z * w0 * s + w0**2)
    if kind == "moving_average":
        w = np.exp(p[:, :1])
        return np.exp(-1j * np.pi * f[None, :] * w) * np.sinc(f[None, :] * w)
    raise ValueError(kind)


def _grid(kind: str) -> np.ndarray:
    if kind == "none":
        return np.zeros((1, 0))
    if kind == "first_order":
        return np.log(np.geomspace(0.002, 20.0, 70))[:, None]
    if kind == "moving_average":
        return np.log(np.geomspace(0.005, 5.0, 70))[:, None]
    f0, z = np.meshgrid(np.log(np.geomspace(0.02, 30.0, 50)), np.log(_ZETAS), indexing="ij")
    return np.column_stack([f0.ravel(), z.ravel()])


_LAG_BOUNDS = {
    "none": ([], []),
    "first_order": ([np.log(1e-4)], [np.log(100.0)]),
    "moving_average": ([np.log(1e-4)], [np.log(20.0)]),
    "second_order": ([np.log(1e-3), np.log(0.05)], [np.log(200.0), np.log(10.0)]),
}


def _to_model(kind: str, p: np.ndarray, delay_s: float, accel_s2: float = 0.0) -> SensorModel:
    a = float(accel_s2)
    if kind == "first_order":
        return SensorModel(kind, delay_s=float(delay_s), tau_s=float(np.exp(p[0])), accel_s2=a)
    if kind == "second_order":
        return SensorModel(kind, delay_s=float(delay_s), f0_hz=float(np.exp(p[0])), zeta=float(np.exp(p[1])),
                           accel_s2=a)
    if kind == "moving_average":
        return SensorModel(kind, delay_s=float(delay_s), window_s=float(np.exp(p[0])), accel_s2=a)
    return SensorModel("none", delay_s=float(delay_s), accel_s2=a)


def _hann_kernel(segment_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Offsets (Hz) and weights of the Hann window's spectral kernel ``|W(nu)|^2`` (sum 1)."""
    x = np.arange(-6.0, 6.0 + 1e-9, 0.25)
    k = (0.5 * np.sinc(x) + 0.25 * np.sinc(x - 1) + 0.25 * np.sinc(x + 1)) ** 2
    return x / segment_s, k / k.sum()


@dataclass(frozen=True, eq=False)
class _Expectation:
    """Welch's expectation of a model at the fit's bins, as weights over the Hann kernel's offsets.

    The measured H1 at ``f_i`` is ``back_i sum_j weight_ij model(f_i - nu_j)``: the true response
    smoothed by the kernel, the pre-shift undone around it and the hold's magnitude applied. Built
    once per fit (it does not depend on the family or the parameters).
    """

    f: np.ndarray  # (F,) bin frequencies
    nu: np.ndarray  # (K,) kernel offsets, Hz
    fg: np.ndarray  # (F, K) the frequencies f_i - nu_j the model is evaluated at
    om2g: np.ndarray  # (F, K) (2 pi fg)^2
    weight: np.ndarray  # (F, K) complex: kernel * hold magnitude * exp(2j pi fg shift)
    back: np.ndarray  # (F,) exp(-2j pi f shift)


def _expectation(f: np.ndarray, segment_s: float, shift_s: float, hold_s: float) -> _Expectation:
    nu, kern = _hann_kernel(segment_s) if np.isfinite(segment_s) else (np.zeros(1), np.ones(1))
    fg = f[:, None] - nu[None, :]
    weight = np.exp(2j * np.pi * fg * shift_s) * kern[None, :] * _hold_gain(fg, hold_s)
    return _Expectation(f, nu, fg, (2 * np.pi * fg) ** 2, weight, np.exp(-2j * np.pi * f * shift_s))


def _lag_and_delay(kind: str, p: np.ndarray, fg: np.ndarray) -> tuple[np.ndarray | float, float]:
    """The lag at ``fg`` (shape (F, K)) split into a part and a pure delay (s) that factorises over the kernel.

    A moving average is ``sinc(f w)`` and a delay of ``w / 2``; the other families have no delay part.
    """
    if kind == "none":
        return 1.0, 0.0
    if kind == "moving_average":
        w = float(np.exp(p[0]))
        return np.sinc(fg * w), 0.5 * w
    return _lag(kind, p[None, :], fg.ravel())[0].reshape(fg.shape), 0.0


def _predict(kind: str, x: np.ndarray, n_lag: int, ex: _Expectation) -> np.ndarray:
    """Welch's expectation of the model ``x = (lag params, delay, accel, gain)`` at the bins, complex (F,).

    The delay's ``exp(-2j pi (f_i - nu_j) D)`` is ``exp(-2j pi f_i D) exp(2j pi nu_j D)``: the kernel sum
    becomes one matrix-vector product and no exponential is taken over the (F, K) grid.
    """
    lag, lag_delay = _lag_and_delay(kind, x[:n_lag], ex.fg)
    delay = x[n_lag] + lag_delay
    a = (lag * (1.0 - x[n_lag + 1] * ex.om2g)) * ex.weight
    smoothed = a @ np.exp(2j * np.pi * ex.nu * delay)
    return x[-1] * smoothed * (ex.back * np.exp(-2j * np.pi * ex.f * delay))


def _grid_starts(kind, f, H, w, hold_s, delay_grid):
    """Best grid points of one family, without and with the acceleration term: two start vectors.

    Each start is ``(lag params, delay, accel, gain)``; the gain (and ``gain * accel``) are solved in
    closed form at every grid point.
    """
    hold = _hold_gain(f, hold_s)
    P = _grid(kind)
    L = _lag(kind, P, f) * hold[None, :]
    w2 = w**2
    om2 = (2 * np.pi * f) ** 2
    E = np.exp(-2j * np.pi * f[:, None] * delay_grid[None, :])  # (F, ND)
    # model = a L E - b om^2 L E (a: gain, b = a * accel_s2): two real linear parameters per grid point
    c1 = (((w2 * np.conj(H))[None, :] * L) @ E).real  # (P, ND)
    c2 = -(((w2 * om2 * np.conj(H))[None, :] * L) @ E).real
    l2 = np.abs(L) ** 2
    g11 = (w2[None, :] * l2).sum(axis=1)[:, None]
    g12 = -(w2[None, :] * om2[None, :] * l2).sum(axis=1)[:, None]
    g22 = (w2[None, :] * om2[None, :] ** 2 * l2).sum(axis=1)[:, None]
    det = g11 * g22 - g12**2
    with np.errstate(divide="ignore", invalid="ignore"):
        a2 = (g22 * c1 - g12 * c2) / det
        b2 = (g11 * c2 - g12 * c1) / det
    can_two = np.isfinite(a2) & np.isfinite(b2) & (b2 * np.sign(a2) >= 0)  # accel_s2 = b / a >= 0
    total = (w2 * np.abs(H) ** 2).sum()
    one = c1**2 / g11
    starts = {}
    for with_accel in (False, True):
        two = can_two & with_accel
        rss = total - np.where(two, a2 * c1 + b2 * c2, one)
        ip, idl = np.unravel_index(int(np.argmin(rss)), rss.shape)
        if two[ip, idl]:
            gain0, accel0 = a2[ip, idl], b2[ip, idl] / a2[ip, idl]
        else:
            gain0, accel0 = c1[ip, idl] / g11[ip, 0], 0.0
        starts[with_accel] = np.concatenate([P[ip], [delay_grid[idl], accel0, gain0]])
    return starts


def _fit_kind(kind, x0, H, w, ex: _Expectation, with_accel=True):
    """Least squares for one family from ``x0``. Returns (lag params, delay, accel, gain, rss).

    ``with_accel=False`` holds the acceleration term at 0.
    """
    n_lag = x0.size - 3

    def resid(x):
        r = w * (H - _predict(kind, x, n_lag, ex))
        return np.concatenate([r.real, r.imag])

    lo, hi = _LAG_BOUNDS[kind]
    lb = np.array(lo + [0.0, 0.0, -np.inf])  # a pure delay is never negative (causal sensor)
    ub = np.array(hi + [30.0, _MAX_ACCEL_S2 if with_accel else 1e-9, np.inf])  # 1e-9 s^2: a 10 um arm
    x0 = np.clip(x0, lb + 1e-13, ub - 1e-13)
    sol = optimize.least_squares(resid, x0, bounds=(lb, ub), method="trf", x_scale="jac")
    x = sol.x
    return x[:n_lag], float(x[n_lag]), float(x[n_lag + 1]), float(x[-1]), float(2.0 * sol.cost)


_BIC_MARGIN = 6.0
#: Bins the least-squares fit evaluates at most.
_MAX_FIT_BINS = 600


def _n_params(model: SensorModel) -> int:
    """Parameters of a fitted model: lag parameters, delay, gain and (when used) the acceleration term."""
    return len(model.params()) + 2 + int(model.accel_s2 > 0)


def _degenerate(model: SensorModel) -> bool:
    """A second order with zeta >= 3 is a first order with a second pole far outside the band."""
    return model.kind == "second_order" and model.zeta >= _MAX_ZETA


def fit_sensor_model(
    resp: FrequencyResponse,
    used: np.ndarray,
    hold_s: float = 0.0,
    delay_guess_s: float = 0.0,
    kinds: tuple[str, ...] = FIT_KINDS,
    min_bins: int = _MIN_BINS,
) -> BodeFit:
    """Fit every family in ``kinds`` and keep the one with the lowest BIC.

    Parameters
    ----------
    resp : FrequencyResponse
        The measurement.
    used : numpy.ndarray
        Boolean mask of the bins to fit (:func:`select_band`).
    hold_s : float
        Update period of a held tilt (0 when every sample is new).
    delay_guess_s : float
        A delay of the right order (the correlation delay); sets the delay grid's range.
    kinds : tuple of str
        Families to try.
    min_bins : int
        Fewest significant bins accepted (8; fewer give start values only, for a time-domain fit).

    Returns
    -------
    BodeFit

    Raises
    ------
    NotIdentifiable
        When fewer than 8 of the bins have a significant coherence (0.1 % false-alarm level):
        the motion does not excite enough band.
    """
    used = np.asarray(used, dtype=bool)
    strict = significant_coherence(resp.n_segments)
    n_sig = int(np.count_nonzero(used & (resp.coherence >= strict)))
    if n_sig < min_bins:
        raise NotIdentifiable(
            f"too little band: only {n_sig} frequency bins with a significant coherence (>= {strict:.2f}; "
            f"need {min_bins}); the motion does not excite the tilt sensor enough"
        )
    idx = np.flatnonzero(used)
    if idx.size > _MAX_FIT_BINS:
        # A long log has thousands of bins, crowded at high frequency on the log axis the models vary
        # along; a log-spaced subset keeps the fit's cost bounded (each bin is evaluated ~100 times
        # through the window kernel per residual).
        pick = np.unique(np.searchsorted(resp.f_hz[idx], np.geomspace(resp.f_hz[idx[0]], resp.f_hz[idx[-1]],
                                                                        _MAX_FIT_BINS)).clip(0, idx.size - 1))
        idx = idx[pick]
    f, H = resp.f_hz[idx], resp.H[idx]
    sigma = np.sqrt(resp.sigma[idx] ** 2 + (_MODEL_ERROR * np.abs(H)) ** 2)
    w = 1.0 / sigma
    d_hi = max(1.0, 2.0 * abs(delay_guess_s) + 0.5)
    delay_grid = np.arange(0.0, d_hi, 0.08 / f.max())
    n = 2 * f.size
    candidates = {}
    ex = _expectation(f, resp.segment_s, resp.shift_s, hold_s)
    for kind in kinds:
        starts = _grid_starts(kind, f, H, w, hold_s, delay_grid)
        # each family with and without the acceleration term; the term must earn its own penalty
        for with_accel in (False, True):
            p, d, acc, g, rss = _fit_kind(kind, starts[with_accel], H, w, ex, with_accel=with_accel)
            k = p.size + 2 + int(with_accel)
            score = n * np.log(max(rss, 1e-300) / n) + k * np.log(n)
            if kind not in candidates or score < candidates[kind][2]:
                candidates[kind] = (_to_model(kind, p, d, acc if with_accel else 0.0), rss, float(score), g)
    eligible = [k for k in candidates if not _degenerate(candidates[k][0])] or list(candidates)
    lowest = min(candidates[k][2] for k in eligible)
    # Occam: the family with the fewest parameters whose BIC is within "strong evidence" (6) of the
    # lowest wins -- a resonance cancelled by an acceleration term must not beat a plain delay by luck.
    close = [k for k in eligible if candidates[k][2] <= lowest + _BIC_MARGIN]
    best = min(close, key=lambda k: (_n_params(candidates[k][0]), candidates[k][2]))
    model, rss, _, g = candidates[best]
    return BodeFit(
        model=model,
        response=resp,
        band_hz=(float(f.min()), float(f.max())),
        cost=float(rss),
        candidates={k: v[:3] for k, v in candidates.items()},
        gain=float(g),
        hold_s=float(hold_s),
        used=used,
    )
