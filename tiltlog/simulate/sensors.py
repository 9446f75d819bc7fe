"""The three sensors of the bench, each a function from the true :class:`Motion` to logged samples.

* :func:`tilt_sensor` -- CMPS10-like: an accelerometer at a lever arm (gravity plus tangential
  and centripetal acceleration, tilt = atan2 of the two components), sampled at its internal
  rate, filtered (moving average / first / second order / none), a constant output delay,
  noise, quantisation, +-85 deg clip, and the output held between updates.
* :func:`gyro` -- MLX90609-like: omega + bias (constant + random walk, eq. 11-14) + white
  noise, 16 Hz first-order low-pass, +-75 deg/s saturation, then the MCU's ADC (eq. 2).
* :func:`encoder` -- counts per revolution.

All angles in degrees, rates in deg/s, times in seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from tiltlog.simulate.config import STANDARD_GRAVITY_M_S2, RigConfig
from tiltlog.simulate.profiles import Motion

__all__ = [
    "sample_times", "TiltSensorTrace", "accelerometer_tilt_deg", "tilt_sensor", "tilt_filter_coefficients", "gyro",
    "encoder",
]


def sample_times(rate_hz: float, duration_s: float, jitter_s: float, rng: np.random.Generator) -> np.ndarray:
    """Times in seconds at which a channel is sampled: ``k / rate_hz`` in ``[0, duration_s)``, plus jitter.

    The jitter is Gaussian with std ``jitter_s``, clipped to +-0.45 of a period so the
    times stay increasing; the first sample is never earlier than 0.
    """
    n = int(np.floor(duration_s * rate_hz - 1e-9)) + 1
    t = np.arange(n) / rate_hz
    if jitter_s > 0:
        t = t + np.clip(rng.normal(0.0, jitter_s, n), -0.45 / rate_hz, 0.45 / rate_hz)
        t[0] = max(t[0], 0.0)
    return t


def tilt_filter_coefficients(config: RigConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(b, a)`` of the tilt sensor's digital filter at its internal rate.

    ``moving_average``: ``b = ones(N) / N``, ``a = [1]``; ``first_order`` / ``second_order``: the
    bilinear transform of ``1 / (1 + s tau)`` and ``w0^2 / (s^2 + 2 zeta w0 s + w0^2)``
    (``tau = 1 / (2 pi bandwidth)``, ``w0`` set so the -3 dB point is ``tilt_bandwidth_hz``);
    ``none``: ``b = [1]``, ``a = [1]``.
    """
    fs = config.tilt_rate_hz
    kind = config.tilt_filter
    if kind == "moving_average":
        n = config.window_samples
        return np.full(n, 1.0 / n), np.array([1.0])
    if kind == "first_order":
        tau = 1.0 / (2 * np.pi * config.tilt_bandwidth_hz)
        return signal.bilinear([1.0], [tau, 1.0], fs=fs)
    if kind == "second_order":
        w0 = 2 * np.pi * config.tilt_f0_hz
        return signal.bilinear([w0**2], [1.0, 2 * config.tilt_zeta * w0, w0**2], fs=fs)
    return np.array([1.0]), np.array([1.0])


@dataclass(frozen=True, eq=False)
class TiltSensorTrace:
    """What the tilt sensor did, for tests and diagnostics.

    Attributes
    ----------
    update_t_s : numpy.ndarray
        Times of the internal accelerometer samples (one per update), shape (m,).
    raw_deg : numpy.ndarray
        atan2 tilt of the accelerometer at those times (dynamic acceleration included), shape (m,).
    output_deg : numpy.ndarray
        The output value computed from each update (filtered, noisy, quantised, clipped), shape (m,);
        readable from ``update_t_s + tilt_delay_s`` until the next one.
    polled_deg : numpy.ndarray
        The output read at the poll times, shape (n,).
    """

    update_t_s: np.ndarray
    raw_deg: np.ndarray
    output_deg: np.ndarray
    polled_deg: np.ndarray


def accelerometer_tilt_deg(motion: Motion, lever_arm_m: float) -> np.ndarray:
    """Tilt (deg) an accelerometer at ``lever_arm_m`` from the pivot reads, on the motion's grid.

    Specific force in the pendulum's frame: tangential ``g sin(theta) + r theta''``, along the
    arm towards the pivot ``g cos(theta) + r theta'^2``; tilt = atan2(tangential, radial).
    """
    g = STANDARD_GRAVITY_M_S2
    th = np.deg2rad(motion.theta_deg)
    om = np.deg2rad(motion.omega_dps)
    al = np.deg2rad(motion.alpha_dps2)
    f_tangential = g * np.sin(th) + lever_arm_m * al
    f_radial = g * np.cos(th) + lever_arm_m * om**2
    return np.rad2deg(np.arctan2(f_tangential, f_radial))


def tilt_sensor(config: RigConfig, motion: Motion, poll_t_s: np.ndarray, rng: np.random.Generator) -> TiltSensorTrace:
    """Simulate the CMPS10-like tilt sensor and read its output at ``poll_t_s``.

    The internal clock runs at ``tilt_rate_hz`` with a random phase relative to the MCU. Each
    update: accelerometer tilt at its time, the digital filter (started in steady state at the
    pre-roll's rest value), + offset, + white noise (``tilt_noise_deg``), rounded to
    ``tilt_resolution_deg``, clipped to +-``tilt_range_deg``. A poll at time t reads the output of
    the latest update at or before ``t - tilt_delay_s``.
    """
    period = 1.0 / config.tilt_rate_hz
    phase = rng.uniform(0.0, period)
    j0 = int(np.ceil((motion.t_s[0] - phase) / period))
    j1 = int(np.floor((config.duration_s - phase) / period))
    update_t = phase + np.arange(j0, j1 + 1) * period
    raw = np.interp(update_t, motion.t_s, accelerometer_tilt_deg(motion, config.lever_arm_m))

    b, a = tilt_filter_coefficients(config)
    zi = signal.lfilter_zi(b, a) * raw[0] if len(b) > 1 or len(a) > 1 else None
    filtered = signal.lfilter(b, a, raw, zi=zi)[0] if zi is not None else raw.copy()

    out = filtered + config.tilt_offset_deg
    if config.tilt_noise_deg > 0:
        out = out + rng.normal(0.0, config.tilt_noise_deg, out.shape)
    if config.tilt_resolution_deg > 0:
        out = np.round(out / config.tilt_resolution_deg) * config.tilt_resolution_deg
    out = np.clip(out, -config.tilt_range_deg, config.tilt_range_deg)

    idx = np.searchsorted(update_t + config.tilt_delay_s, poll_t_s, side="right") - 1
    if idx.size and idx[0] < 0:  # cannot happen with the pre-roll; guard anyway
        raise RuntimeError("tilt sensor polled before its first output")
    return TiltSensorTrace(update_t, raw, out, out[idx])


def gyro(config: RigConfig, motion: Motion, sample_t_s: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Simulate the MLX90609-like gyro read by the ADC at ``sample_t_s``.

    On the fine grid: ``omega + b`` with ``b = gyro_bias_dps + b_R``, ``b_R`` a random walk
    (zero at t = 0, std ``gyro_bias_rw_dps_per_sqrt_s * sqrt(t)``) -- eq. 1 with eq. 11-14 --
    plus white noise scaled so that the RMS noise *after* the low-pass is ``gyro_noise_dps``;
    then the first-order low-pass ``y_k = a y_{k-1} + (1 - a) x_k``, ``a = exp(-2 pi f_c dt)``,
    then saturation at +-``gyro_range_dps``. At each sample time: V = V0 + scale * omega (eq. 2),
    code = round(V / Vref * 2**bits) clipped to the ADC's range, and the reading
    omega = (code * Vref / 2**bits - V0) / scale.

    Returns
    -------
    gyro_dps : numpy.ndarray
        The readings, shape (n,).
    bias_dps : numpy.ndarray
        The true bias b at the sample times, shape (n,).
    """
    t = motion.t_s
    dt = t[1] - t[0]
    n = t.shape[0]
    i0 = int(np.argmin(np.abs(t)))  # the grid point t = 0
    walk = np.cumsum(rng.normal(0.0, config.gyro_bias_rw_dps_per_sqrt_s * np.sqrt(dt), n))
    bias = config.gyro_bias_dps + walk - walk[i0]

    a = float(np.exp(-2 * np.pi * config.gyro_bandwidth_hz * dt))
    # first-order y = a y + (1-a) x passes white noise with variance gain (1 - a) / (1 + a)
    noise_in = config.gyro_noise_dps * np.sqrt((1 + a) / (1 - a))
    x = motion.omega_dps + bias + rng.normal(0.0, noise_in, n)
    y, _ = signal.lfilter([1 - a], [1.0, -a], x, zi=[a * (motion.omega_dps[0] + bias[0])])
    y = np.clip(y, -config.gyro_range_dps, config.gyro_range_dps)

    analog = np.interp(sample_t_s, t, y)
    volts = config.gyro_zero_rate_v + config.gyro_scale_v_per_dps * analog
    levels = 2**config.gyro_adc_bits
    lsb_v = config.adc_vref_v / levels
    code = np.clip(np.round(volts / lsb_v), 0, levels - 1)
    reading = (code * lsb_v - config.gyro_zero_rate_v) / config.gyro_scale_v_per_dps
    return reading, np.interp(sample_t_s, t, bias)


def encoder(config: RigConfig, motion: Motion, sample_t_s: np.ndarray) -> np.ndarray:
    """Encoder angle in degrees at ``sample_t_s``: ``round(theta * cpr / 360) * 360 / cpr``."""
    theta = np.interp(sample_t_s, motion.t_s, motion.theta_deg)
    return np.round(theta / config.encoder_step_deg) * config.encoder_step_deg
