"""Seeded recordings of a real pendulum rig, as a user's logger writes them -- for the diagnosis corpus.

Independent of ``tiltlog.simulate`` (and of ``tests/sysid_sim.py``): what matters here is what real
recordings do that simulated ones do not.

* A pendulum swing (a decaying swing, pushed again now and then, rests between), its true angle
  on a fine grid, at ``swing_hz`` with a slowly varying amplitude.
* The IMU's rows at ``rate_hz`` (a little jitter): a gyro ``scale * rate + bias + noise`` (bias
  walking), quantised to its LSB (``lsb_per_dps``), through a first-order lag (``gyro_lag_s``); a
  tilt sensor (a first-order lag and a pure delay, updating at ``tilt_update_hz`` and held
  between, quantised to ``tilt_quant_deg``).
* The reference: an encoder sampled at every row (``reference="encoder"``, quantised), or a
  motion-capture angle logged at the IMU's rows (``reference="mocap"``): updates at irregular
  steps of 5-156 ms (most 8-12 ms, some dropouts) with a latency, held (the same value repeated)
  on the rows between.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tiltlog.log import Log

__all__ = ["Rig", "Recording", "record", "to_log", "write_csv"]


@dataclass(frozen=True)
class Rig:
    """What a recording is made of (every field has a realistic default)."""

    rate_hz: float = 100.0
    duration_s: float = 60.0
    swing_hz: float = 0.8
    amplitude_deg: float = 30.0
    gyro_scale: float = 1.0
    gyro_bias_dps: float = 0.8
    gyro_noise_dps: float = 0.05
    gyro_walk_dps_per_sqrt_s: float = 0.01
    lsb_per_dps: float = 131.0
    gyro_lag_s: float = 0.005
    tilt_delay_s: float = 0.06
    tilt_tau_s: float = 0.08
    tilt_update_hz: float = 75.0
    tilt_quant_deg: float = 0.1
    tilt_noise_deg: float = 0.05
    reference: str = "encoder"          # or "mocap"
    encoder_quant_deg: float = 360.0 / 4096
    mocap_latency_s: float = 0.01
    mocap_noise_deg: float = 0.03


@dataclass(frozen=True)
class Recording:
    """A recording's rows (internal units: s, deg, deg/s) and its truth."""

    t_s: np.ndarray
    tilt_deg: np.ndarray
    gyro_dps: np.ndarray
    reference_deg: np.ndarray
    truth_deg: np.ndarray
    tilt_new: np.ndarray
    rig: Rig


def _lowpass(x, tau_s, fs):
    if tau_s <= 0:
        return x
    a = np.exp(-1.0 / (tau_s * fs))
    from scipy.signal import lfilter

    return lfilter([1 - a], [1, -a], x, zi=[a * x[0]])[0]


def record(seed: int, rig: Rig = Rig()) -> Recording:
    """One recording of ``rig`` (see the module docstring)."""
    rng = np.random.default_rng(seed)
    fine = 2000.0
    n_f = int(rig.duration_s * fine)
    tf = np.arange(n_f) / fine
    # amplitude: pushes (raised, decaying) with rests at the start and the end
    amp = np.zeros(n_f)
    push_t = 2.0 + rng.uniform(0, 1.0)
    while push_t < rig.duration_s - 6.0:
        a0 = rig.amplitude_deg * rng.uniform(0.5, 1.0)
        decay = rng.uniform(8.0, 25.0)
        rise = np.clip((tf - push_t) / 1.5, 0, 1)
        amp = np.maximum(amp, a0 * rise * np.exp(-np.clip(tf - push_t - 1.5, 0, None) / decay) * (tf >= push_t))
        push_t += rng.uniform(8.0, 20.0)
    amp *= np.clip((rig.duration_s - 2.0 - tf) / 2.0, 0, 1)
    f = rig.swing_hz * (1 + 0.03 * np.sin(2 * np.pi * tf / rig.duration_s + rng.uniform(0, 6.28)))
    phase = 2 * np.pi * np.cumsum(f) / fine + rng.uniform(0, 2 * np.pi)
    theta = 2.0 + amp * np.sin(phase)
    rate = np.gradient(theta) * fine

    n = int(rig.duration_s * rig.rate_hz)
    t = (np.arange(n) + rng.uniform(-0.1, 0.1, n)) / rig.rate_hz
    t = np.clip(np.maximum.accumulate(t), 0, tf[-1])
    tr = np.interp(t, tf, theta)
    # gyro: scale * rate (through its lag) + walking bias + noise, quantised to its LSB
    rate_lag = _lowpass(rate, rig.gyro_lag_s, fine)
    walk = np.cumsum(rng.normal(0, rig.gyro_walk_dps_per_sqrt_s / np.sqrt(rig.rate_hz), n))
    g = rig.gyro_scale * np.interp(t, tf, rate_lag) + rig.gyro_bias_dps + walk + rng.normal(0, rig.gyro_noise_dps, n)
    if rig.lsb_per_dps:
        g = np.round(g * rig.lsb_per_dps) / rig.lsb_per_dps
    # tilt sensor: lag + delay, updates at its own rate, held, quantised
    z = _lowpass(theta, rig.tilt_tau_s, fine)
    per = 1.0 / rig.tilt_update_hz
    u = rng.uniform(0, per) + np.arange(int(rig.duration_s / per) + 2) * per
    u = u[u < t[-1]]
    zu = np.interp(u - rig.tilt_delay_s, tf, z) + rng.normal(0, rig.tilt_noise_deg, u.size)
    zu = np.round(zu / rig.tilt_quant_deg) * rig.tilt_quant_deg
    k = np.clip(np.searchsorted(u, t, side="right") - 1, 0, None)
    tilt = zu[k]
    new = np.ones(n, dtype=bool)
    new[1:] = k[1:] != k[:-1]
    # reference
    if rig.reference == "encoder":
        ref = np.round(tr / rig.encoder_quant_deg) * rig.encoder_quant_deg
    elif rig.reference == "mocap":
        steps = np.where(rng.uniform(size=4 * n) < 0.93, rng.uniform(0.005, 0.015, 4 * n),
                         rng.uniform(0.02, 0.156, 4 * n))
        m = np.cumsum(steps)
        m = m[m < t[-1]]
        mv = np.interp(m - rig.mocap_latency_s, tf, theta) + rng.normal(0, rig.mocap_noise_deg, m.size)
        j = np.searchsorted(m, t, side="right") - 1
        ref = np.where(j >= 0, mv[np.clip(j, 0, None)], mv[0])
        ref = np.round(ref, 4)
    else:
        raise ValueError(rig.reference)
    return Recording(t, tilt, g, ref, tr, new, rig)


def to_log(rec: Recording) -> Log:
    """The recording on its own uniform grid (rows taken as uniform, as a logger at a fixed rate)."""
    return Log.from_arrays(rec.tilt_deg, rec.gyro_dps, rec.rig.rate_hz, encoder_deg=rec.reference_deg,
                           truth_deg=rec.truth_deg, tilt_new=rec.tilt_new)


def write_csv(path, rec: Recording, *, names: dict | None = None, time_unit: str = "s", gyro_as: str = "deg/s",
              tilt_as: str = "deg", encoder_as: str = "deg", preamble: tuple[str, ...] = (),
              swap: tuple[str, str] | None = None, duration_s: float | None = None) -> None:
    """Write ``rec`` as a logger would: column ``names`` (channel -> header), the time in ``time_unit``
    (``s``, ``ms``, ``us``: integers for ms / us), the gyro as ``deg/s``, ``rad/s`` or ``lsb:S`` (raw
    integer counts), the tilt as ``deg`` / ``rad``, the encoder as ``deg`` or ``counts:N`` (integer counts),
    ``preamble`` lines before the header (a serial monitor's boot text), two channels' columns ``swap``\\ ped
    (the data of one under the other's header), only the first ``duration_s``."""
    names = {"time": "time", "tilt": "tilt", "gyro": "gyro", "encoder": "encoder", **(names or {})}
    n = rec.t_s.size if duration_s is None else int(duration_s * rec.rig.rate_hz)
    t = np.arange(n) / rec.rig.rate_hz
    cols = {}
    cols["time"] = {"s": [f"{v:.4f}" for v in t], "ms": [str(int(round(v * 1e3))) for v in t],
                    "us": [str(int(round(v * 1e6))) for v in t]}[time_unit]
    tilt = rec.tilt_deg[:n]
    cols["tilt"] = [f"{v:.5g}" for v in (np.deg2rad(tilt) if tilt_as == "rad" else tilt)]
    g = rec.gyro_dps[:n]
    if gyro_as.startswith("lsb:"):
        cols["gyro"] = [str(int(v)) for v in np.round(g * float(gyro_as[4:]))]
    else:
        cols["gyro"] = [f"{v:.6g}" for v in (np.deg2rad(g) if gyro_as == "rad/s" else g)]
    e = rec.reference_deg[:n]
    if encoder_as.startswith("counts:"):
        cols["encoder"] = [str(int(v)) for v in np.round(e * float(encoder_as[7:]) / 360.0)]
    else:
        cols["encoder"] = [f"{v:.6g}" for v in e]
    if swap is not None:
        a, b = swap
        cols[a], cols[b] = cols[b], cols[a]
    order = ["time", "tilt", "gyro", "encoder"]
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        for line in preamble:
            fh.write(line + "\n")
        fh.write(",".join(names[c] for c in order) + "\n")
        for i in range(n):
            fh.write(",".join(cols[c][i] for c in order) + "\n")
