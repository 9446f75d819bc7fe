"""Delay of the tilt sensor by cross-correlation of rates against a reference.

The reference is the encoder when the log has one, else the gyro. Working on *rates*
(central differences of the angles, the gyro as it is) is the same as comparing
band-passed angles: the derivative removes the offset, and a gyro's bias becomes a
constant that the mean removal takes away -- exactly what a detrended, high-passed
gyro-integrated angle would give, without its drift. Both rates are low-passed by the
same zero-phase filter, so the lag is not biased by the filtering.

What the correlation peak measures: for a sensor ``lag + pure delay`` driven by
broadband motion, the peak of the cross-correlation lies between the pure delay and the
low-frequency group delay (the impulse response of the lag, smeared by the motion's
autocorrelation). It is a robust starting value and a fallback; the model's pure delay and
group delay come from the Bode fit (:mod:`tiltlog.sysid.fit`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from tiltlog.errors import NotIdentifiable
from tiltlog.sysid.signals import Prepared, central_rate
from tiltlog.timebase import to_samples

__all__ = ["DelayEstimate", "estimate_delay", "reference_rates"]


@dataclass(frozen=True)
class DelayEstimate:
    """Delay of maximum correlation between the tilt sensor's rate and the reference rate.

    Attributes
    ----------
    delay_s : float
        Lag of the correlation peak in seconds (sub-sample, parabolic refinement).
    delay_samples : int
        ``round(delay_s * sample_rate_hz)``: the delay in samples of the log's base rate.
    quality : float
        Magnitude of the normalised correlation at the peak, 0..1.
    reference : str
        ``"encoder"`` or ``"gyro"``.
    sample_rate_hz : float
        The log's base rate.
    sign : int
        Sign of the correlation at the peak: -1 means the tilt is anti-correlated with the
        reference (a sign mistake in one of the channels).
    lowpass_hz : float
        Cut-off of the zero-phase low-pass applied to both rates.
    """

    delay_s: float
    delay_samples: int
    quality: float
    reference: str
    sample_rate_hz: float
    sign: int = 1
    lowpass_hz: float = float("nan")


def reference_rates(prep: Prepared, reference: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference rate, tilt rate (deg/s, decimated) and the mask of unusable samples.

    Parameters
    ----------
    prep : Prepared
        The decimated log.
    reference : str
        ``"encoder"`` or ``"gyro"``.

    Returns
    -------
    (x_dps, y_dps, bad)
        Reference rate, tilt rate, boolean mask of samples not to use; each shape (m,).
    """
    y = central_rate(prep.tilt_deg, prep.rate_hz)
    if reference == "encoder":
        if prep.encoder_deg is None:
            raise ValueError("reference 'encoder' asked for, but the log has no encoder")
        return central_rate(prep.encoder_deg, prep.rate_hz), y, np.zeros(y.shape, dtype=bool)
    if reference == "gyro":
        return prep.gyro_dps.copy(), y, prep.gyro_bad.copy()
    raise ValueError(f"unknown reference {reference!r}; expected 'encoder' or 'gyro'")


def estimate_delay(
    prep: Prepared,
    reference: str,
    sample_rate_hz: float,
    max_delay_s: float = 5.0,
) -> DelayEstimate:
    """Cross-correlate the tilt sensor's rate with the reference rate.

    Parameters
    ----------
    prep : Prepared
        The decimated log (:func:`tiltlog.sysid.signals.prepare`).
    reference : str
        ``"encoder"`` or ``"gyro"``.
    sample_rate_hz : float
        The log's base rate (for ``delay_samples``).
    max_delay_s : float
        Largest delay searched (capped at a quarter of the log).

    Returns
    -------
    DelayEstimate

    Raises
    ------
    NotIdentifiable
        When either rate is constant over the usable samples.
    """
    x, y, bad = reference_rates(prep, reference)
    fs = prep.rate_hz
    f_lp = min(2.0, 0.2 * fs, 0.3 * prep.tilt_update_hz)
    sos = signal.butter(4, f_lp, fs=fs, output="sos")
    x = np.where(bad, 0.0, x - np.mean(x[~bad]) if (~bad).any() else x)
    y = np.where(bad, 0.0, y - np.mean(y[~bad]) if (~bad).any() else y)
    x = np.where(bad, 0.0, signal.sosfiltfilt(sos, x))
    y = np.where(bad, 0.0, signal.sosfiltfilt(sos, y))
    norm = float(np.sqrt(np.dot(x, x) * np.dot(y, y)))
    if not np.isfinite(norm) or norm <= 0.0:
        what = "tilt" if np.dot(y, y) <= 0 else reference
        raise NotIdentifiable(f"no motion seen by the {what} channel: its rate is zero over the usable log")
    c = signal.correlate(y, x, mode="full", method="fft") / norm
    lags = signal.correlation_lags(y.size, x.size, mode="full")
    max_lag = int(min(max_delay_s, 0.25 * y.size / fs) * fs)
    keep = (lags >= -max_lag // 5) & (lags <= max_lag)
    c, lags = c[keep], lags[keep]
    # the positive peak, unless the negative one is far stronger (a sign mistake): with narrow-band
    # motion the correlation oscillates and a negative lobe can be a little larger than the true peak
    i_pos, i_neg = int(np.argmax(c)), int(np.argmin(c))
    i = i_neg if -c[i_neg] > 2.0 * max(c[i_pos], 0.0) else i_pos
    peak = float(c[i])
    shift = 0.0
    if 0 < i < c.size - 1:
        a, b, d = abs(c[i - 1]), abs(c[i]), abs(c[i + 1])
        den = a - 2 * b + d
        if den < 0:
            shift = float(np.clip(0.5 * (a - d) / den, -0.5, 0.5))
    delay_s = (lags[i] + shift) / fs
    return DelayEstimate(
        delay_s=float(delay_s),
        delay_samples=to_samples(delay_s, sample_rate_hz),
        quality=float(min(1.0, abs(peak))),
        reference=reference,
        sample_rate_hz=float(sample_rate_hz),
        sign=1 if peak >= 0 else -1,
        lowpass_hz=float(f_lp),
    )
