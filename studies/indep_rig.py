"""A second tilt rig, written from physics for the held-out study, independent of ``tiltlog.simulate``.

It models what ``tiltlog simulate`` leaves out, so that a study on its logs is not an inverse crime
(STYLE lesson 16):

* the arm is a rigid body turning about a horizontal pivot; an accelerometer at ``lever_arm_m``
  from the pivot measures the specific force in its own axes, tangential ``g sin(th) + r th''``
  and radial ``g cos(th) + r th'^2`` (the **centripetal** term), each axis with its own white
  noise, and a cross axis that carries noise only;
* the tilt sensor's angle is ``atan2(f_t, sqrt(f_r^2 + f_y^2))``, a pitch **limited to +-90 deg**;
* its internal filter is a **discrete filter at its own clock** (an N-tap moving-average FIR, a
  Butterworth biquad or a one-pole IIR at e.g. 75 or 100 Hz, on an oscillator ``clock_ppm`` off),
  then a FIFO of ``buffer_samples`` (the pure delay), an output register updated at its own output
  rate (a divider of that oscillator), rounding to ``quant_deg``, polled (held) by the logger;
* the gyro has a **scale error** (``gyro_scale``), a bias with random walk, white noise, its own
  Butterworth low-pass, an ADC with range and LSB;
* the encoder has its own counts per revolution;
* motions: ``one-direction`` (min-jerk moves to one side and back), ``swing`` (a damped nonlinear
  pendulum, energy pumped by smooth pushes), ``fast`` (bursts of band-limited motion up to ~4 Hz),
  ``mixed`` (slow moves with oscillations of varying frequency on top).

Logs are CSV files with columns ``t, tilt, gyro, encoder, truth`` (seconds, deg, deg/s), one row per
logger tick, so they go through tiltlog's real reader. :func:`true_sensor` gives the tilt chain's true
small-signal response, computed numerically from the filter coefficients.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import integrate, signal

__all__ = ["IndepRig", "MOTIONS", "RIGS", "Motion", "TrueSensor", "motion", "record", "write_csv",
           "specific_force", "pitch_deg", "internal_filter", "true_sensor", "true_response"]

G_M_S2 = 9.80665
MOTIONS = ("one-direction", "swing", "fast", "mixed")
_PREROLL_S = 4.0
_KIND = {"fir": "moving_average", "biquad": "second_order", "iir1": "first_order"}


@dataclass(frozen=True)
class IndepRig:
    """One rig: every physical choice, units in the names."""

    name: str
    log_rate_hz: float = 100.0
    sim_rate_hz: float = 2000.0
    # tilt sensor
    internal_rate_hz: float = 75.0
    clock_ppm: float = 2000.0  # an RC oscillator inside the sensor: 0.2 % fast
    filter_kind: str = "fir"  # fir (moving average of fir_taps), biquad (Butterworth), iir1 (one pole)
    fir_taps: int = 45
    cutoff_hz: float = 0.5
    buffer_samples: int = 15
    output_rate_hz: float = 75.0
    quant_deg: float = 0.1
    accel_noise_m_s2: float = 0.03
    lever_arm_m: float = 0.05
    # arm (for the swing)
    pendulum_length_m: float = 0.45
    damping_1_s: float = 0.08
    # gyro
    gyro_scale: float = 1.03
    gyro_bias_dps: float = 0.7
    gyro_bias_walk_dps_rt_s: float = 0.004
    gyro_noise_dps_rt_hz: float = 0.03  # white noise, per-sample sigma = this * sqrt(sim rate) (two-sided)
    gyro_cutoff_hz: float = 25.0
    gyro_range_dps: float = 300.0
    gyro_lsb_dps: float = 0.073
    # encoder
    encoder_cpr: int = 4096

    @property
    def true_kind(self) -> str:
        """The tiltlog model family that matches this rig's internal filter."""
        return _KIND[self.filter_kind]


#: The rigs of the study: varied filters, clocks, delays, log rates (100-500 Hz), noise, lever arms.
RIGS = (
    IndepRig("R1 FIR 45 taps @75 Hz, 0.2 s, log 100 Hz"),
    IndepRig("R2 biquad 0.5 Hz @100 Hz, 0.1 s, log 200 Hz, r 0.15 m", log_rate_hz=200.0, internal_rate_hz=100.0,
             output_rate_hz=50.0, filter_kind="biquad", cutoff_hz=0.5, buffer_samples=10, lever_arm_m=0.15, clock_ppm=-3000.0,
             gyro_scale=0.96, pendulum_length_m=0.6),
    IndepRig("R3 one-pole 0.3 Hz @50 Hz, 0.3 s, log 100 Hz, r 0.3 m", internal_rate_hz=50.0, output_rate_hz=50.0,
             filter_kind="iir1", cutoff_hz=0.3, buffer_samples=15, lever_arm_m=0.3, gyro_scale=1.02,
             pendulum_length_m=0.35, gyro_cutoff_hz=16.0),
    IndepRig("R4 FIR 20 taps @100 Hz, 0.05 s, out 50 Hz, log 500 Hz, noisy", log_rate_hz=500.0, sim_rate_hz=4000.0,
             internal_rate_hz=100.0, output_rate_hz=50.0, fir_taps=20, buffer_samples=5, accel_noise_m_s2=0.15,
             gyro_scale=0.98, gyro_noise_dps_rt_hz=0.1, gyro_cutoff_hz=50.0),
    IndepRig("R5 one-pole 1 Hz @200 Hz, 0.25 s, log 250 Hz, gyro +-150", log_rate_hz=250.0, internal_rate_hz=200.0,
             output_rate_hz=40.0, filter_kind="iir1", cutoff_hz=1.0, buffer_samples=50, gyro_scale=1.05,
             gyro_range_dps=150.0, gyro_bias_walk_dps_rt_s=0.02, lever_arm_m=0.1, clock_ppm=800.0),
    IndepRig("R6 biquad 0.25 Hz @75 Hz, 0.4 s, log 100 Hz", filter_kind="biquad", cutoff_hz=0.25, buffer_samples=30,
             gyro_scale=0.97, gyro_bias_dps=-1.5, lever_arm_m=0.08, pendulum_length_m=0.8),
)


@dataclass(frozen=True, eq=False)
class Motion:
    """True motion on the fine grid: angle (rad), rate (rad/s), angular acceleration (rad/s^2)."""

    t_s: np.ndarray
    theta_rad: np.ndarray
    omega_rad_s: np.ndarray
    alpha_rad_s2: np.ndarray


def _min_jerk(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2)


def _from_angle(t: np.ndarray, th: np.ndarray) -> Motion:
    om = np.gradient(th, t)
    return Motion(t, th, om, np.gradient(om, t))


def _one_direction(t, rng, scale=1.0) -> np.ndarray:
    th = np.zeros_like(t)
    t0, level, side = 1.0, 0.0, 1.0 if rng.random() < 0.5 else -1.0
    while t0 < t[-1]:
        target = 0.0 if level != 0.0 else side * math.radians(rng.uniform(20, 60)) * scale
        dur = rng.uniform(1.5, 4.0)
        th = np.where(t >= t0, level + (target - level) * _min_jerk((t - t0) / dur), th)
        level, t0 = target, t0 + dur + rng.uniform(1.0, 3.0)
    return th


def _bursts(t, rng, f_lo=0.3, f_hi=4.0, amp_deg=10.0) -> np.ndarray:
    freqs = np.exp(rng.uniform(math.log(f_lo), math.log(f_hi), 8))
    amps = 1.0 / freqs
    ph = rng.uniform(0, 2 * math.pi, freqs.size)
    x = (amps[:, None] * np.sin(2 * math.pi * freqs[:, None] * t[None, :] + ph[:, None])).sum(axis=0)
    x *= math.radians(amp_deg) / np.std(x)
    env = np.zeros_like(t)
    t0 = 1.0
    while t0 < t[-1]:  # bursts of 4-10 s with smooth edges, pauses of 1-3 s
        dur = rng.uniform(4.0, 10.0)
        env = np.maximum(env, _min_jerk((t - t0) / 1.0) * (1 - _min_jerk((t - t0 - dur) / 1.0)))
        t0 += dur + 2.0 + rng.uniform(1.0, 3.0)
    return x * env


def _swing(rig: IndepRig, t: np.ndarray, rng) -> Motion:
    w0sq = G_M_S2 / rig.pendulum_length_m
    th0 = math.radians(rng.uniform(20, 35)) * (1 if rng.random() < 0.5 else -1)
    e_target = w0sq * (1 - math.cos(th0))
    release = 1.0

    def rhs(tt, y):
        th, om = y
        if tt < release:
            return [0.0, 0.0]
        e = 0.5 * om**2 + w0sq * (1 - math.cos(th))
        push = 3.0 * math.tanh(om / 0.3) * max(0.0, e_target - e) / e_target  # a hand keeps it going
        return [om, -w0sq * math.sin(th) - rig.damping_1_s * om + push]

    sol = integrate.solve_ivp(rhs, (t[0], t[-1]), [th0, 0.0], t_eval=t, max_step=0.01, rtol=1e-8, atol=1e-10)
    th, om = sol.y
    al = np.array([rhs(tt, (a, b))[1] for tt, a, b in zip(t, th, om)])
    return Motion(t, th, om, al)


def motion(rig: IndepRig, kind: str, duration_s: float, rng: np.random.Generator) -> Motion:
    """The true motion ``kind`` (one of :data:`MOTIONS`) from -preroll to ``duration_s`` on the fine grid."""
    t = np.arange(-_PREROLL_S, duration_s + 1.0, 1.0 / rig.sim_rate_hz)
    if kind == "swing":
        return _swing(rig, t, rng)
    if kind == "one-direction":
        th = _one_direction(t, rng)
    elif kind == "fast":
        th = _bursts(t, rng)
    elif kind == "mixed":
        th = _one_direction(t, rng, 0.6) + _bursts(t, rng, 0.4, 2.5, 6.0)
    else:
        raise ValueError(f"unknown motion {kind!r}; expected one of {MOTIONS}")
    return _from_angle(t, th)


def specific_force(theta_rad, omega_rad_s, alpha_rad_s2, lever_arm_m):
    """Tangential and radial specific force (m/s^2) at ``lever_arm_m`` below the pivot of an arm at ``theta``.

    Position ``r (sin th, -cos th)``; acceleration ``r th'' e_t + r th'^2 e_r`` with e_t the tangent and
    e_r towards the pivot; the accelerometer reads acceleration minus gravity.
    """
    th = np.asarray(theta_rad)
    f_t = G_M_S2 * np.sin(th) + lever_arm_m * np.asarray(alpha_rad_s2)
    f_r = G_M_S2 * np.cos(th) + lever_arm_m * np.asarray(omega_rad_s) ** 2
    return f_t, f_r


def pitch_deg(f_t, f_r, f_y=0.0):
    """The sensor's pitch in deg, ``atan2(f_t, sqrt(f_r^2 + f_y^2))``: always within +-90 deg."""
    return np.degrees(np.arctan2(f_t, np.hypot(f_r, f_y)))


def _actual_rate_hz(rig: IndepRig) -> float:
    """The internal clock's true rate: its nominal rate off by ``clock_ppm``."""
    return rig.internal_rate_hz * (1 + rig.clock_ppm * 1e-6)


def internal_filter(rig: IndepRig) -> tuple[np.ndarray, np.ndarray]:
    """The tilt sensor's internal filter (b, a) at its internal clock; DC gain 1."""
    if rig.filter_kind == "fir":
        return np.full(rig.fir_taps, 1.0 / rig.fir_taps), np.array([1.0])
    if rig.filter_kind == "biquad":
        return signal.butter(2, rig.cutoff_hz, fs=rig.internal_rate_hz)
    if rig.filter_kind == "iir1":
        p = math.exp(-2 * math.pi * rig.cutoff_hz / rig.internal_rate_hz)
        return np.array([1 - p]), np.array([1.0, -p])
    raise ValueError(f"unknown filter kind {rig.filter_kind!r}")


@dataclass(frozen=True)
class TrueSensor:
    """The tilt chain's true small-signal figures (what ``identify`` should find)."""

    kind: str
    pure_delay_s: float  # the FIFO plus the mean age of the output register's value when the logger polls it
    group_delay_s: float  # pure delay plus the filter's group delay at low frequency
    bandwidth_hz: float  # -3 dB of the filter's magnitude


def true_response(rig: IndepRig, f_hz) -> np.ndarray:
    """The tilt chain's complex small-signal response at ``f_hz`` (the lever arm's term left out).

    The internal filter's response at its clock times the pure delay of :func:`true_sensor` (the
    output register's and the poll's holds counted at their mean age).
    """
    b, a = internal_filter(rig)
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    _, h = signal.freqz(b, a, worN=f, fs=_actual_rate_hz(rig))
    return h * np.exp(-2j * np.pi * f * true_sensor(rig).pure_delay_s)


def true_sensor(rig: IndepRig) -> TrueSensor:
    """Numerically, from the filter's coefficients (scipy ``freqz`` / ``group_delay``)."""
    b, a = internal_filter(rig)
    fs = _actual_rate_hz(rig)
    f = np.linspace(1e-4, fs / 2, 200001)
    _, h = signal.freqz(b, a, worN=f, fs=fs)
    below = np.nonzero(np.abs(h) < 1 / math.sqrt(2))[0]
    i = below[0]
    m0, m1 = abs(h[i - 1]), abs(h[i])
    bw = f[i - 1] + (f[i] - f[i - 1]) * (m0 - 1 / math.sqrt(2)) / (m0 - m1)
    _, gd = signal.group_delay((b, a), w=[0.01], fs=fs)
    # mean ages: the logger's poll of the output register (their clocks drift apart), and without a
    # divider the register's own sampling of the internal values
    hold_s = 0.5 / rig.output_rate_hz
    if not _output_divider(rig):
        hold_s += 0.5 / rig.internal_rate_hz
    pure = rig.buffer_samples / fs + hold_s
    return TrueSensor(rig.true_kind, pure, pure + float(gd[0]) / fs, float(bw))


def _output_divider(rig: IndepRig) -> int:
    """Internal samples per output update when the output clock divides the internal one, else 0."""
    k = rig.internal_rate_hz / rig.output_rate_hz
    return int(round(k)) if abs(k - round(k)) < 1e-9 else 0


def _tilt_channel(rig: IndepRig, m: Motion, t_log: np.ndarray, rng) -> np.ndarray:
    fs = _actual_rate_hz(rig)
    t_int = np.arange(m.t_s[0] + rng.uniform(0, 1 / fs), m.t_s[-1], 1 / fs)
    th = np.interp(t_int, m.t_s, m.theta_rad)
    om = np.interp(t_int, m.t_s, m.omega_rad_s)
    al = np.interp(t_int, m.t_s, m.alpha_rad_s2)
    f_t, f_r = specific_force(th, om, al, rig.lever_arm_m)
    s = rig.accel_noise_m_s2
    ang = pitch_deg(f_t + s * rng.standard_normal(t_int.size), f_r + s * rng.standard_normal(t_int.size),
                    s * rng.standard_normal(t_int.size))
    b, a = internal_filter(rig)
    filt, _ = signal.lfilter(b, a, ang, zi=signal.lfilter_zi(b, a) * ang[0])
    k = rig.buffer_samples
    fifo = np.concatenate([np.full(k, filt[0]), filt[: filt.size - k]])
    div = _output_divider(rig)
    if div:  # the output register is loaded every div-th internal sample
        t_out, v_out = t_int[::div], fifo[::div]
    else:  # an output clock of its own on the same oscillator holds the latest internal value
        t_out = np.arange(t_int[0] + rng.uniform(0, 1 / fs), t_int[-1], fs / rig.internal_rate_hz / rig.output_rate_hz)
        v_out = fifo[np.searchsorted(t_int, t_out, side="right") - 1]
    v_out = np.round(v_out / rig.quant_deg) * rig.quant_deg
    return v_out[np.searchsorted(t_out, t_log, side="right") - 1]


def _gyro_channel(rig: IndepRig, m: Motion, t_log: np.ndarray, rng) -> np.ndarray:
    fs = rig.sim_rate_hz
    n = m.t_s.size
    bias = rig.gyro_bias_dps + np.cumsum(rig.gyro_bias_walk_dps_rt_s * math.sqrt(1 / fs) * rng.standard_normal(n))
    raw = rig.gyro_scale * np.degrees(m.omega_rad_s) + bias + rig.gyro_noise_dps_rt_hz * math.sqrt(fs) * rng.standard_normal(n)
    b, a = signal.butter(2, rig.gyro_cutoff_hz, fs=fs)
    lp, _ = signal.lfilter(b, a, raw, zi=signal.lfilter_zi(b, a) * raw[0])
    v = np.clip(np.interp(t_log, m.t_s, lp), -rig.gyro_range_dps, rig.gyro_range_dps)
    return np.round(v / rig.gyro_lsb_dps) * rig.gyro_lsb_dps


def record(rig: IndepRig, kind: str, duration_s: float, seed: int) -> dict[str, np.ndarray]:
    """One recording on the logger's clock: ``t`` (s), ``tilt``, ``gyro``, ``encoder``, ``truth`` (deg, deg/s)."""
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3)]
    m = motion(rig, kind, duration_s, rngs[0])
    t_log = np.arange(0.0, duration_s, 1.0 / rig.log_rate_hz)
    truth = np.degrees(np.interp(t_log, m.t_s, m.theta_rad))
    q = 360.0 / rig.encoder_cpr
    return {
        "t": t_log,
        "tilt": _tilt_channel(rig, m, t_log, rngs[1]),
        "gyro": _gyro_channel(rig, m, t_log, rngs[2]),
        "encoder": np.round(truth / q) * q,
        "truth": truth,
    }


def write_csv(path: str | Path, rec: dict[str, np.ndarray]) -> None:
    """Write a recording as CSV (``t,tilt,gyro,encoder,truth``), atomically."""
    from tiltlog.io.atomic import atomic_write

    cols = ("t", "tilt", "gyro", "encoder", "truth")
    data = np.column_stack([rec[c] for c in cols])
    with atomic_write(path) as fh:
        fh.write(",".join(cols) + "\n")
        np.savetxt(fh, data, fmt=["%.6f", "%.2f", "%.4f", "%.5f", "%.5f"], delimiter=",")
