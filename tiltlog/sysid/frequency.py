"""Measured frequency response of the tilt sensor against a reference (Welch H1 with coherence).

``H = Pxy / Pxx`` with ``x`` the reference rate and ``y`` the tilt sensor's rate (both
from :func:`tiltlog.sysid.delay.reference_rates`): the ratio of rates equals the ratio
of angles, ``tilt / angle``. Spectra are :func:`scipy.signal.welch` and :func:`scipy.signal.csd`
as :mod:`tiltlog.sysid.spectra` computes them (Hann window, 50 % overlap, linear detrend per segment,
one FFT per signal), summed
over the runs of the log where the reference is usable (a saturated gyro is left out).

Two known operators are undone so that ``H`` is the sensor's own response:

* against the gyro, the tilt rate is a central difference but the gyro is a true rate:
  ``H`` is divided by the central difference's gain ``sinc(2 f / rate)``;
* the tilt rate may be advanced by ``shift_s`` before the spectra (it keeps the bias of
  a short-segment H1 small for long delays); ``H`` is multiplied back by its exact
  ``exp(-2j pi f shift)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from tiltlog.errors import NotIdentifiable
from tiltlog.sysid.delay import reference_rates
from tiltlog.sysid.signals import Prepared, central_rate_gain, good_runs
from tiltlog.sysid.spectra import auto_density, cross_density, segment_fft

__all__ = ["FrequencyResponse", "measure_response", "default_segment_s"]


@dataclass(frozen=True, eq=False)
class FrequencyResponse:
    """A measured frequency response, tilt sensor relative to the reference angle.

    Attributes
    ----------
    f_hz : numpy.ndarray
        Frequencies in Hz, shape (k,), without 0.
    H : numpy.ndarray
        Complex response (tilt / reference angle), shape (k,).
    coherence : numpy.ndarray
        Magnitude-squared coherence, 0..1, shape (k,).
    sigma : numpy.ndarray
        Standard error of ``H`` per bin (``sqrt((1 - coh) Pyy / (Pxx n_segments))``), shape (k,).
    n_segments : int
        Number of Welch segments averaged.
    reference : str
        ``"encoder"`` or ``"gyro"``.
    rate_hz : float
        The rate the spectra were computed at (decimated).
    segment_s : float
        Welch segment length (its Hann window smooths the true response along frequency).
    shift_s : float
        The advance applied to the tilt before the spectra (already undone on ``H``).
    """

    f_hz: np.ndarray
    H: np.ndarray
    coherence: np.ndarray
    sigma: np.ndarray
    n_segments: int
    reference: str
    rate_hz: float
    segment_s: float = float("inf")
    shift_s: float = 0.0

    @property
    def magnitude_db(self) -> np.ndarray:
        """``20 log10 |H|``, shape (k,)."""
        return 20.0 * np.log10(np.maximum(np.abs(self.H), 1e-300))

    @property
    def phase_deg(self) -> np.ndarray:
        """Phase of ``H`` in degrees, unwrapped along frequency, shape (k,)."""
        return np.degrees(np.unwrap(np.angle(self.H)))


def default_segment_s(duration_s: float) -> float:
    """Welch segment length: a fifth of the log (9 half-overlapping segments), between 10 s and 120 s.

    A log shorter than 30 s gets a third of its length (five half-overlapping segments, the
    fewest a coherence means anything with): 10 s logs identify, with wider intervals.

    Long segments matter for a sluggish sensor: the part of a segment's output that is the
    lag's response to motion *before* the segment is an error of H1 that only averages out
    as ``tau / sqrt(T_segment * T_log)``.
    """
    return float(np.clip(duration_s / 5.0, min(10.0, duration_s / 3.0), 120.0))


def measure_response(
    prep: Prepared,
    reference: str,
    shift_s: float = 0.0,
    segment_s: float | None = None,
) -> FrequencyResponse:
    """Welch H1 estimate of the tilt sensor's response against ``reference``.

    Parameters
    ----------
    prep : Prepared
        The decimated log.
    reference : str
        ``"encoder"`` or ``"gyro"``.
    shift_s : float
        Advance the tilt by this much before the spectra (rounded to decimated samples,
        undone exactly on ``H``); normally the correlation delay.
    segment_s : float or None
        Welch segment length; default :func:`default_segment_s`.

    Returns
    -------
    FrequencyResponse

    Raises
    ------
    NotIdentifiable
        When the usable stretches of the log hold fewer than three segments.
    """
    x, y, bad = reference_rates(prep, reference)
    fs = prep.rate_hz
    s = max(0, int(round(shift_s * fs)))
    if s:
        x, bad, y = x[:-s], bad[:-s], y[s:]
    duration_s = x.size / fs
    seg_s = default_segment_s(duration_s) if segment_s is None else float(segment_s)
    nperseg = int(2 ** round(np.log2(seg_s * fs)))
    step = nperseg // 2
    runs = good_runs(bad, nperseg)
    if sum(1 + (b - a - nperseg) // step for a, b in runs) < 3:
        usable = sum(b - a for a, b in good_runs(bad, 1)) / fs
        raise NotIdentifiable(
            f"too little usable log for a frequency response: {usable:.0f} s usable, need three "
            f"{nperseg / fs:.0f} s segments, each within one stretch free of gyro saturation"
        )
    pxx = pyy = pxy = 0.0
    n_seg = 0
    for a, b in runs:
        k = 1 + (b - a - nperseg) // step
        X, Y = segment_fft(x[a:b], fs, nperseg, detrend="linear"), segment_fft(y[a:b], fs, nperseg, detrend="linear")
        f = X.f_hz
        pxx = pxx + k * auto_density(X)
        pyy = pyy + k * auto_density(Y)
        pxy = pxy + k * cross_density(X, Y)
        n_seg += k
    pxx, pyy, pxy = pxx / n_seg, pyy / n_seg, pxy / n_seg
    f, pxx, pyy, pxy = f[1:], pxx[1:], pyy[1:], pxy[1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        H = pxy / pxx
        coh = np.clip(np.abs(pxy) ** 2 / (pxx * pyy), 0.0, 1.0)
        sigma = np.sqrt((1.0 - coh) * pyy / (pxx * n_seg))
    H = np.where(np.isfinite(H), H, 0.0)
    coh = np.where(np.isfinite(coh), coh, 0.0)
    sigma = np.where(np.isfinite(sigma), sigma, np.inf)
    if reference == "gyro":
        H = H / central_rate_gain(f, fs)
    H = H * np.exp(-2j * np.pi * f * s / fs)
    return FrequencyResponse(
        f_hz=f, H=H, coherence=coh, sigma=sigma, n_segments=int(n_seg), reference=reference, rate_hz=float(fs),
        segment_s=nperseg / fs, shift_s=s / fs,
    )
