"""A small seeded rig simulator for the filter tests.

true angle -> tilt = lag + pure delay (+ noise, 0.1 deg quantisation, held at a slower
update rate); gyro = d theta/dt + bias + random walk + noise.  The angle obeys the
filters' discrete model exactly, ``theta_k = theta_{k-1} + Ts (omega_{k-1})``, so the
noise-free cases are exact tests.  The lags are discretised with a first-order hold
(``scipy.signal.cont2discrete(..., method="foh")``), which is exact for that
piecewise-linear angle.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import cont2discrete, lfilter, lfilter_zi

from tiltlog.log import Log
from tiltlog.sysid.model import SensorModel


def true_angle(n, fs, rng, amp_deg=20.0):
    """A swinging pendulum-like angle: a few sinusoids with random phases, starting near rest."""
    t = np.arange(n) / fs
    freqs = np.array([0.15, 0.4, 0.9, 1.7])
    amps = amp_deg * np.array([1.0, 0.5, 0.25, 0.1])
    ph = rng.uniform(0, 2 * np.pi, freqs.size)
    ramp = np.clip(t / 2.0, 0, 1)  # fade in over 2 s so the rig starts at rest
    return ramp * (amps[None] * np.sin(2 * np.pi * freqs[None] * t[:, None] + ph[None])).sum(1)


def apply_lag(theta, fs, sensor):
    """The sensor's lag (no delay) on the grid, starting at rest."""
    dt = 1.0 / fs
    if sensor.kind == "none":
        return theta.copy()
    if sensor.kind == "moving_average":
        L = max(1, int(round(sensor.window_s * fs)))
        pad = np.concatenate([np.full(L - 1, theta[0]), theta])
        c = np.cumsum(np.concatenate([[0.0], pad]))
        return (c[L:] - c[:-L]) / L
    if sensor.kind == "first_order":
        num, den = [1.0], [sensor.tau_s, 1.0]
    else:
        w0 = 2 * math.pi * sensor.f0_hz
        num, den = [w0 ** 2], [1.0, 2 * sensor.zeta * w0, w0 ** 2]
    b, a, _ = cont2discrete((num, den), dt, method="foh")
    b = np.ravel(b)
    return lfilter(b, a, theta, zi=lfilter_zi(b, a) * theta[0])[0]


def simulate(seed=0, fs=100.0, duration_s=60.0, sensor=None, update_hz=None, tilt_noise_deg=0.3,
             quant_deg=0.1, bias_dps=0.5, rw_dps_rts=0.01, gyro_noise_dps=None, noise_free=False, amp_deg=20.0):
    """Simulate a log; returns ``(log, sensor)`` with ``log.truth_deg`` set.

    ``update_hz``: rate at which the tilt sensor outputs a new value (None: every sample).
    ``noise_free``: no tilt noise, no quantisation, constant bias, no gyro noise.
    """
    rng = np.random.default_rng(seed)
    sensor = sensor or SensorModel("first_order", delay_s=0.3, tau_s=0.5)
    n = int(round(duration_s * fs))
    dt = 1.0 / fs
    theta = true_angle(n, fs, rng, amp_deg)
    omega = np.empty(n)
    omega[:-1] = np.diff(theta) / dt
    omega[-1] = omega[-2]
    if noise_free:
        bias = np.full(n, bias_dps)
        gnoise = np.zeros(n)
    else:
        bias = bias_dps + np.cumsum(rng.standard_normal(n)) * rw_dps_rts * math.sqrt(dt)
        sig = 0.03 * math.sqrt(fs) if gyro_noise_dps is None else gyro_noise_dps
        gnoise = rng.standard_normal(n) * sig
    gyro = omega + bias + gnoise
    lagged = apply_lag(theta, fs, sensor)
    N = int(round(sensor.delay_s * fs))
    y = np.concatenate([np.full(N, lagged[0]), lagged[:n - N]]) if N else lagged
    if not noise_free:
        y = y + rng.standard_normal(n) * tilt_noise_deg
        if quant_deg:
            y = np.round(y / quant_deg) * quant_deg
    new = np.ones(n, bool)
    if update_hz is not None and update_hz < fs:
        inst = np.unique(np.floor(np.arange(0, duration_s, 1.0 / update_hz) * fs).astype(int))
        inst = inst[inst < n]
        new = np.zeros(n, bool)
        new[inst] = True
        held_idx = np.maximum.accumulate(np.where(new, np.arange(n), 0))
        y = y[held_idx]
    log = Log.from_arrays(y, gyro, fs, encoder_deg=theta, truth_deg=theta, tilt_new=new)
    return log, sensor
