"""The gyro's own lag: its output low-pass (MLX90609: 16 Hz) delays the rate by ~10 ms.

Integrated over the N samples of the output predictor, that lag costs ``tau_g * rate`` degrees at
every instant (0.6 deg at 60 deg/s), more than the rest of the error budget of a good filter. It is
identified against the encoder: the phase of the cross spectrum of the encoder rate (central
difference: zero phase) and the gyro follows a first-order lag, ``phi(f) = -atan(2 pi f tau_g)``,
fitted over the bins where the coherence is high. Without an encoder it is unknown (NaN).

A gyro that clips often (a swing beyond its range, every half period) leaves no clean stretch
long enough for a spectrum (or only short, contaminated ones: a phase residual above 10 deg).
The lag is then fitted in the time domain on the unclipped samples
alone: ``gyro ~ a * lag_tau(encoder rate) + b``, the encoder rate smoothed without phase (its
counts make it noisy) and ``lag_tau`` the Tustin discretisation of ``1 / (1 + s tau)``; ``a`` and
``b`` are solved by least squares for each ``tau``, ``tau`` by a bounded scalar search.

Interval (spectral fit only): the phase of a Welch cross spectrum over ``n`` segments has the
variance ``(1 - C) / (2 n C)`` at coherence ``C``; the fit's curvature gives the variance of
``tau``, widened by the fit's reduced chi-square when it exceeds 1 (bins of a Hann window and
half-overlapping segments are not independent, and the lag is not exactly first order), and the
90 % interval is ``+- t_{0.95, bins-1} sd``, at least the lag a phase error of
:data:`PHASE_FLOOR_DEG` makes at the top of the band (``tan(1.5 deg) / (2 pi f_max)``: 2 ms when the
motion reaches 2 Hz; on slow runs of ``tiltlog simulate`` the fit read 0.5-3 ms short, consistently).
The time-domain fallback has no interval (NaN).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize, signal, stats

from tiltlog.sysid.signals import Prepared, central_rate, good_runs
from tiltlog.sysid.spectra import auto_density, cross_density, segment_fft

__all__ = ["GyroLag", "estimate_gyro_lag"]

_SEGMENT_S = 8.0
_MIN_BINS = 5
_MAX_RMS_PHASE_DEG = 10.0  # a spectrum fit worse than this on a clipping gyro gives way to the time domain
_SETTLE_S = 1.0            # time-domain fit: skip the smoothing/lag filters' start
_MIN_TIME_DOMAIN_S = 10.0  # ... and needs this much unclipped data
_SMOOTH_HZ = 8.0           # zero-phase smoothing of the encoder rate (above the motion, below the gyro's lag)
_MIN_RATE_STD_DPS = 1.0    # ... and some motion
#: Phase error no spectrum of a real rig is free of, degrees (the interval's floor).
PHASE_FLOOR_DEG = 1.5


@dataclass(frozen=True)
class GyroLag:
    """First-order lag of the gyro against the encoder.

    Attributes
    ----------
    lag_s : float
        Time constant (= low-frequency group delay) of the gyro's lag in seconds; NaN when unknown.
    n_bins : int
        Frequency bins the fit used.
    band_hz : tuple of float
        Lowest and highest bin used (NaN when none).
    rms_phase_deg : float
        RMS phase residual of the fit, degrees.
    interval_s : tuple of float
        90 % interval of ``lag_s`` (NaN when unknown).
    """

    lag_s: float
    n_bins: int = 0
    band_hz: tuple[float, float] = (math.nan, math.nan)
    rms_phase_deg: float = math.nan
    interval_s: tuple[float, float] = (math.nan, math.nan)


def estimate_gyro_lag(prep: Prepared, coherence_min: float = 0.9) -> GyroLag:
    """Fit the gyro's first-order lag against the encoder rate (see the module docstring)."""
    if prep.encoder_deg is None:
        return GyroLag(math.nan)
    fs = prep.rate_hz
    nper = int(_SEGMENT_S * fs)
    rate = central_rate(prep.encoder_deg, fs)
    pxy = pxx = pyy = None
    n_seg = 0
    for a, b in good_runs(prep.gyro_bad, nper):
        X, Y = segment_fft(rate[a:b], fs, nper), segment_fft(prep.gyro_dps[a:b], fs, nper)
        f, sxy, sxx, syy = X.f_hz, cross_density(X, Y), auto_density(X), auto_density(Y)
        w = b - a
        n_seg += X.n_segments
        pxy = w * sxy if pxy is None else pxy + w * sxy
        pxx = w * sxx if pxx is None else pxx + w * sxx
        pyy = w * syy if pyy is None else pyy + w * syy
    if pxy is None:
        return _lag_in_time_domain(prep, rate)
    with np.errstate(divide="ignore", invalid="ignore"):
        coh = np.abs(pxy) ** 2 / (pxx * pyy)
    use = (f >= 0.2) & (f <= min(0.35 * fs, 25.0)) & (coh >= coherence_min)
    if np.count_nonzero(use) < _MIN_BINS:
        return GyroLag(math.nan)
    fu, phi = f[use], np.angle(pxy[use])
    wt = coh[use] / (1.0 - np.minimum(coh[use], 0.999999))  # ~ inverse phase variance

    def cost(tau: float) -> float:
        r = np.angle(np.exp(1j * (phi + np.arctan(2 * np.pi * fu * tau))))
        return float(np.sum(wt * r * r))

    res = optimize.minimize_scalar(cost, bounds=(0.0, 0.1), method="bounded", options={"xatol": 1e-6})
    tau = float(res.x)
    resid = np.angle(np.exp(1j * (phi + np.arctan(2 * np.pi * fu * tau))))
    rms_deg = float(np.degrees(np.sqrt(np.mean(resid**2))))
    if rms_deg > _MAX_RMS_PHASE_DEG and prep.gyro_bad.any():
        # the clean stretches were contaminated (clipping between them): not a first-order lag
        return _lag_in_time_domain(prep, rate)
    return GyroLag(tau, int(fu.size), (float(fu[0]), float(fu[-1])), rms_deg,
                   _interval(tau, fu, coh[use], resid, max(n_seg, 1)))


def _interval(tau: float, f: np.ndarray, coh: np.ndarray, resid: np.ndarray, n_seg: int) -> tuple[float, float]:
    """90 % interval of the spectral fit's ``tau`` (see the module docstring)."""
    c = np.minimum(coh, 0.999999)
    var = (1.0 - c) / (2.0 * n_seg * c)
    om = 2 * np.pi * f
    g = om / (1.0 + (om * tau) ** 2)          # d(phase)/d(tau)
    info = float(np.sum(g * g / var))
    dof = max(f.size - 1, 1)
    chi2 = float(np.sum(resid**2 / var)) / dof
    sd = math.sqrt(max(chi2, 1.0) / info) if info > 0 else math.inf
    half = max(float(stats.t.ppf(0.95, dof)) * sd, math.tan(math.radians(PHASE_FLOOR_DEG)) / (2 * math.pi * f.max()))
    return (max(tau - half, 0.0), tau + half)


def _lag_in_time_domain(prep: Prepared, rate_dps: np.ndarray) -> GyroLag:
    """The lag fitted on the unclipped samples when no clean stretch suits a spectrum."""
    fs = prep.rate_hz
    start = int(round(_SETTLE_S * fs))
    use = ~prep.gyro_bad
    use[:start] = False
    if np.count_nonzero(use) < _MIN_TIME_DOMAIN_S * fs:
        return GyroLag(math.nan)
    fc = min(_SMOOTH_HZ, 0.25 * fs)
    sos = signal.butter(4, fc, fs=fs, output="sos")
    r = signal.sosfiltfilt(sos, rate_dps)
    g = prep.gyro_dps[use]
    if np.std(r[use]) < _MIN_RATE_STD_DPS:
        return GyroLag(math.nan)

    def fit(tau: float) -> tuple[float, np.ndarray]:
        if tau <= 0:
            x = r
        else:
            b, a = signal.bilinear([1.0], [tau, 1.0], fs=fs)
            x = signal.lfilter(b, a, r, zi=signal.lfilter_zi(b, a) * r[0])[0]
        X = np.column_stack([x[use], np.ones(g.size)])
        coef, *_ = np.linalg.lstsq(X, g, rcond=None)
        return float(np.sum((g - X @ coef) ** 2)), coef

    res = optimize.minimize_scalar(lambda t: fit(t)[0], bounds=(0.0, 0.1), method="bounded", options={"xatol": 1e-6})
    tau = float(res.x)
    if not 0.0 < tau < 0.0999:
        return GyroLag(math.nan)
    return GyroLag(tau, 0, (0.0, float(fc)), math.nan)
