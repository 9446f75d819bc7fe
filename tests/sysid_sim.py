"""A small seeded generator of logs with KNOWN truth, for the sysid tests and benchmark.

Independent of ``tiltlog.simulate`` on purpose: it is the oracle the identification is
checked against, written straight from the sensor model's definition.

How a log is made
-----------------
1. A true angle on a fine uniform grid (``fine_hz``): band-limited random motion, built
   in the frequency domain (rate spectrum flat between ``band_hz``), times an envelope
   that varies the swing amplitude and rests at the start, middle and end. Resting at
   both ends makes the signal periodic, so filtering by FFT is exact (no edge effects).
2. The tilt sensor's *internal* output ``z = lag(theta)(t - delay)`` by multiplying the
   spectrum with :meth:`SensorModel.response` (continuous-time model, exact).
3. Raw samples at jittered times (``jitter`` = fraction of a base period, uniform):
   gyro ``sign * scale * clip(rate + bias + noise)``; encoder ``theta`` quantised; tilt
   ``z + noise`` quantised to 0.1 deg, sampled at the sensor's own update instants
   (``tilt_update_hz``, random phase) or at the raw base times.
4. Everything put on the uniform grid as :func:`tiltlog.io.align` does: gyro and encoder
   by linear interpolation, tilt by zero-order hold of its latest sample (``tilt_new``).

Truth
-----
The hold adds, on average, the mean age of the held value (about half an update period)
to the delay the log shows. That belongs to the sensor as the user sees it, so
``truth.model.delay_s = internal_delay_s + hold_delay_s`` (measured exactly from the
generated sample times), with the lag parameters unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from tiltlog.log import Log
from tiltlog.sysid.model import SensorModel

__all__ = ["SimTruth", "simulate_log", "slow_pure_delay_log"]


@dataclass(frozen=True)
class SimTruth:
    """What a simulated log really contains."""

    model: SensorModel  # delay_s = internal + hold delay: what identify should find
    internal_delay_s: float
    hold_delay_s: float
    rate_hz: float
    gyro_bias_dps: float
    gyro_clip_dps: float | None
    saturation_fraction: float

    @property
    def delay_samples(self) -> float:
        return self.model.delay_s * self.rate_hz

    @property
    def group_delay_samples(self) -> float:
        return self.model.group_delay_s * self.rate_hz


def _motion(rng, n, fine_hz, band_hz, rate_rms_dps):
    """Band-limited random angle (deg) with a flat rate spectrum in ``band_hz``."""
    f = np.fft.rfftfreq(n, 1.0 / fine_hz)
    lo, hi = band_hz
    shape = (f / lo) ** 2 / (1 + (f / lo) ** 2) / np.sqrt(1 + (f / hi) ** 8)
    spec = (rng.normal(size=f.size) + 1j * rng.normal(size=f.size)) * shape
    spec[0] = 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        ang = np.where(f > 0, spec / (2j * np.pi * np.where(f > 0, f, 1.0)), 0.0)
    rate = np.fft.irfft(spec, n)
    return np.fft.irfft(ang, n) * (rate_rms_dps / rate.std())


def _envelope(rng, t, duration_s, rest_s, loud):
    """Smooth 0..1 envelope: rests at start, middle and end, varying swing amplitude."""
    ramp = 2.0
    mid = duration_s / 2

    def window(a, b):  # 1 inside [a, b], raised-cosine ramps
        x = np.clip((t - a) / ramp, 0, 1) * np.clip((b - t) / ramp, 0, 1)
        return 0.5 - 0.5 * np.cos(np.pi * x)

    env = window(rest_s, mid - rest_s / 2) + window(mid + rest_s / 2, duration_s - rest_s)
    k = np.arange(1, 4)
    phases = rng.uniform(0, 2 * np.pi, k.size)
    wobble = 1.0 + 0.35 * np.sum(np.sin(2 * np.pi * k[:, None] * t / duration_s + phases[:, None]), axis=0) / 2
    env = env * np.clip(wobble, 0.3, None)
    if loud is not None:  # (start fraction, stop fraction, amplitude factor)
        a, b, k = loud
        env = env * (1 + (k - 1) * window(a * duration_s, b * duration_s))
    return env


def simulate_log(
    seed: int,
    model: SensorModel,
    *,
    rate_hz: float = 200.0,
    duration_s: float = 240.0,
    tilt_update_hz: float | None = None,
    jitter: float = 0.0,
    band_hz: tuple[float, float] = (0.05, 4.0),
    rate_rms_dps: float = 25.0,
    tilt_noise_deg: float = 0.05,
    tilt_quant_deg: float = 0.1,
    gyro_bias_dps: float = 1.3,
    gyro_noise_dps: float = 0.2,
    gyro_clip_dps: float | None = None,
    gyro_sign: float = 1.0,
    gyro_scale: float = 1.0,
    encoder: bool = True,
    encoder_quant_deg: float = 0.02,
    rest_s: float = 8.0,
    offset_deg: float = 3.0,
    loud: tuple[float, float, float] | None = None,
) -> tuple[Log, SimTruth]:
    """Simulate a log of the rig; see the module docstring.

    Parameters
    ----------
    seed : int
        Seed of ``numpy.random.default_rng``.
    model : SensorModel
        The tilt sensor's lag and *internal* delay (``delay_s``, before the hold).
    rate_hz : float
        Base rate of the log grid (and nominal rate of gyro, encoder).
    tilt_update_hz : float or None
        Tilt sensor update rate when slower than ``rate_hz`` (held samples).
    jitter : float
        Timestamp jitter of the raw samples as a fraction of ``1/rate_hz`` (uniform, peak-to-peak).
    gyro_scale : float
        Multiplies the logged gyro: ``1/57.2958`` emulates rad/s read as deg/s.
    loud : (start, stop, factor) or None
        Swing ``factor`` times harder between the fractions ``start`` and ``stop`` of the log
        (to saturate the gyro during part of it).

    Returns
    -------
    (Log, SimTruth)
    """
    rng = np.random.default_rng(seed)
    fine_hz = max(4.0 * rate_hz, 2000.0)
    n_fine = int(round(duration_s * fine_hz))
    t_fine = np.arange(n_fine) / fine_hz
    theta = offset_deg + _envelope(rng, t_fine, duration_s, rest_s, loud) * _motion(
        rng, n_fine, fine_hz, band_hz, rate_rms_dps
    )
    f = np.fft.rfftfreq(n_fine, 1.0 / fine_hz)
    spec = np.fft.rfft(theta)
    rate = np.fft.irfft(spec * 2j * np.pi * f, n_fine)
    z = np.fft.irfft(spec * model.response(f), n_fine)

    n = int(round(duration_s * rate_hz))
    t_grid = np.arange(n) / rate_hz
    t_raw = np.clip(t_grid + jitter * rng.uniform(-0.5, 0.5, n) / rate_hz, 0.0, t_grid[-1])
    t_raw = np.maximum.accumulate(t_raw)

    true_rate = np.interp(t_raw, t_fine, rate)
    g = true_rate + gyro_bias_dps + rng.normal(0.0, gyro_noise_dps, n)
    sat = 0.0
    if gyro_clip_dps is not None:
        sat = float(np.mean(np.abs(g) >= gyro_clip_dps))
        g = np.clip(g, -gyro_clip_dps, gyro_clip_dps)
    gyro = np.interp(t_grid, t_raw, gyro_sign * gyro_scale * g)

    enc = None
    if encoder:
        e_raw = np.round(np.interp(t_raw, t_fine, theta) / encoder_quant_deg) * encoder_quant_deg
        enc = np.interp(t_grid, t_raw, e_raw)

    if tilt_update_hz is not None and tilt_update_hz < rate_hz:
        period = 1.0 / tilt_update_hz
        m = int(duration_s * tilt_update_hz) + 2
        u = rng.uniform(0, period) + np.arange(m) * period
        u = u + jitter * rng.uniform(-0.5, 0.5, m) / rate_hz
        u = np.maximum.accumulate(u[u < t_grid[-1]])
    else:
        u = t_raw
    y = np.interp(u, t_fine, z) + rng.normal(0.0, tilt_noise_deg, u.size)
    y = np.round(y / tilt_quant_deg) * tilt_quant_deg
    k = np.clip(np.searchsorted(u, t_grid, side="right") - 1, 0, None)
    tilt = y[k]
    tilt_new = np.ones(n, dtype=bool)
    tilt_new[1:] = k[1:] != k[:-1]
    started = np.searchsorted(u, t_grid, side="right") - 1 >= 0
    age = (t_grid - u[k])[started & (t_grid > rest_s)]
    hold_delay_s = float(age.mean())

    log = Log.from_arrays(
        tilt, gyro, rate_hz, encoder_deg=enc, truth_deg=np.interp(t_grid, t_fine, theta), tilt_new=tilt_new
    )
    truth = SimTruth(
        model=replace(model, delay_s=model.delay_s + hold_delay_s),
        internal_delay_s=model.delay_s,
        hold_delay_s=hold_delay_s,
        rate_hz=rate_hz,
        gyro_bias_dps=gyro_bias_dps,
        gyro_clip_dps=gyro_clip_dps,
        saturation_fraction=sat,
    )
    return log, truth


def slow_pure_delay_log() -> Log:
    """30 s at 100 Hz of a 0.4 s pure-delay tilt on two slow sinusoids (0.1, 0.17 Hz), quantised to 0.1 deg,
    with a noisy gyro and a 0.02 deg encoder: the group delay is known, its split into pure delay and lag is not."""
    fs, n = 100.0, 3000
    t = np.arange(n) / fs
    rng = np.random.default_rng(5)
    theta = 15 * np.sin(2 * np.pi * 0.1 * t) + 5 * np.sin(2 * np.pi * 0.17 * t)
    tilt = np.round((15 * np.sin(2 * np.pi * 0.1 * (t - 0.4)) + 5 * np.sin(2 * np.pi * 0.17 * (t - 0.4))
                     + rng.normal(0, 0.1, n)) / 0.1) * 0.1
    gyro = np.gradient(theta) * fs + rng.normal(0, 0.2, n)
    return Log.from_arrays(tilt, gyro, fs, encoder_deg=np.round(theta / 0.02) * 0.02)
