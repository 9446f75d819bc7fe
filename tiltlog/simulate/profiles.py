"""The true motion of the bench: theta(t) and its derivatives on a fine, uniform time grid.

One function per experiment of the paper:

* :func:`one_direction` -- slow tilts one way and back by hand (Fig. 11, Table II):
  minimum-jerk ramps from 0 to 80-100 % of the amplitude, holds, and back.
* :func:`swing` -- a real pendulum (Fig. 12, Table III): released from the amplitude and
  integrated from theta'' = -(g/L) sin(theta) - c theta' + u(t), where u are short pushes at
  the bottom of the swing that restore the amplitude now and then.
* :func:`fast` -- hand-driven bursts of 0.8-3.5 Hz motion the sluggish tilt sensor cannot
  follow (Fig. 13, Table IV) on a slow 0.05 Hz wander of +-10 deg, peak rates 45-65 deg/s, with one short burst in four peaking at
  85-95 deg/s so that the gyro saturates briefly.

Before t = 0 the rig rests at theta(0) (a pre-roll, so the sensors' filters have settled).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from tiltlog.simulate.config import STANDARD_GRAVITY_M_S2, RigConfig

__all__ = ["Motion", "make_motion", "one_direction", "swing", "fast", "PUSH_DURATION_S"]

#: Duration of one push of the swing (a half-sine torque pulse), in seconds.
PUSH_DURATION_S = 0.2

#: Centre frequencies of the ``fast`` bursts in Hz (cycled; each drawn within +-10 %).
FAST_FREQUENCIES_HZ = (0.8, 1.6, 2.5, 3.5)


@dataclass(frozen=True, eq=False)
class Motion:
    """The true angle on the fine grid.

    Attributes
    ----------
    t_s : numpy.ndarray
        Uniform time grid in seconds, shape (n,), starting before 0 (pre-roll); 0 is a grid point.
    theta_deg, omega_dps, alpha_dps2 : numpy.ndarray
        Angle (deg), rate (deg/s) and angular acceleration (deg/s^2), shape (n,).
    pushes_s : tuple of float
        Start times of the pushes (swing only).
    """

    t_s: np.ndarray
    theta_deg: np.ndarray
    omega_dps: np.ndarray
    alpha_dps2: np.ndarray
    pushes_s: tuple[float, ...] = ()


def time_grid(config: RigConfig, preroll_s: float) -> np.ndarray:
    """Fine grid from ``-preroll_s`` (rounded up to a grid point) to ``duration_s + 0.1 s``."""
    fs = config.sim_rate_hz
    n_pre = int(np.ceil(preroll_s * fs))
    n_post = int(np.ceil((config.duration_s + 0.1) * fs))
    return np.arange(-n_pre, n_post + 1) / fs


def _from_angle(t: np.ndarray, theta_deg: np.ndarray) -> Motion:
    dt = t[1] - t[0]
    omega = np.gradient(theta_deg, dt, edge_order=2)
    alpha = np.gradient(omega, dt, edge_order=2)
    return Motion(t, theta_deg, omega, alpha)


def _min_jerk(t: np.ndarray, t0: float, duration: float, start: float, end: float) -> np.ndarray:
    """Minimum-jerk move from ``start`` to ``end`` over [t0, t0 + duration], constant outside."""
    tau = np.clip((t - t0) / duration, 0.0, 1.0)
    return start + (end - start) * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)


def one_direction(config: RigConfig, t: np.ndarray, rng: np.random.Generator) -> Motion:
    """Slow tilts one way and back: rest, ramp up, hold, ramp down, rest, repeated.

    Each ramp is a minimum-jerk move of 3-4.5 s (peak rate 1.875 * height / duration, about
    20 deg/s for the default 40 deg), each height 80-100 % of ``amplitude``.
    """
    amp = config.amplitude
    theta = np.zeros_like(t)
    now = 2.0  # rest at 0 first
    while now < config.duration_s:
        height = amp * rng.uniform(0.8, 1.0)
        up, hold, down, rest = rng.uniform(3.0, 4.5), rng.uniform(3.0, 5.0), rng.uniform(3.0, 4.5), rng.uniform(2.0, 4.0)
        theta += _min_jerk(t, now, up, 0.0, height) - _min_jerk(t, now + up + hold, down, 0.0, height)
        now += up + hold + down + rest
    return _from_angle(t, theta)


def fast(config: RigConfig, t: np.ndarray, rng: np.random.Generator) -> Motion:
    """Bursts of sinusoidal hand motion at 0.8-3.5 Hz on a slow wander.

    A burst at frequency f with peak rate v has amplitude v / (2 pi f) under a Tukey envelope
    (4-6 s, 0.5 s ramps); every fourth burst (the 2nd, 6th, ...) is a 3 s Hann-windowed one
    peaking at 85-95 deg/s, beyond the gyro's 75 deg/s, for a few cycles only.
    """
    theta = np.zeros_like(t)
    now, k = 1.0, 0
    while now < config.duration_s:
        f = FAST_FREQUENCIES_HZ[k % len(FAST_FREQUENCIES_HZ)] * rng.uniform(0.9, 1.1)
        saturating = k % 4 == 1
        length = 3.0 if saturating else rng.uniform(4.0, 6.0)
        peak_dps = rng.uniform(85.0, 95.0) if saturating else rng.uniform(45.0, 65.0)
        amp = peak_dps / (2 * np.pi * f)
        u = (t - now) / length
        inside = (u >= 0) & (u <= 1)
        if saturating:
            env = np.sin(np.pi * u) ** 2
        else:
            r = 0.5 / length  # cosine ramps of 0.5 s
            env = np.where(u < r, 0.5 * (1 - np.cos(np.pi * u / r)), np.where(u > 1 - r, 0.5 * (1 - np.cos(np.pi * (1 - u) / r)), 1.0))
        phase = rng.uniform(0, 2 * np.pi)
        theta += np.where(inside, amp * env * np.sin(2 * np.pi * f * (t - now) + phase), 0.0)
        now += length + rng.uniform(0.5, 1.5)
        k += 1
    # slow wander of the hand, starting at rest: 5 deg * (1 - cos(2 pi 0.05 Hz t)), either sign
    wander_deg = 5.0 * rng.choice([-1.0, 1.0])
    theta += wander_deg * (1 - np.cos(2 * np.pi * 0.05 * np.clip(t, 0, None)))
    return _from_angle(t, theta)


def swing(config: RigConfig, t: np.ndarray, rng: np.random.Generator) -> Motion:
    """A pendulum released from rest at ``amplitude`` and re-excited by pushes.

    Integrates theta'' = -(g/L) sin(theta) - c theta' + u(t) with scipy's DOP853 (rtol 1e-10)
    segment by segment. About every ``push_interval_s`` (70-130 % of it), at the next pass
    through the bottom, a push u = P sin(pi s / 0.2 s) in the direction of motion raises the
    speed there to that of a swing of 85-100 % of the amplitude (no push when it is already
    faster). The acceleration is the right-hand side itself, not a numerical derivative.
    """
    g, length, c = STANDARD_GRAVITY_M_S2, config.pendulum_length_m, config.pendulum_damping_per_s
    amp = np.deg2rad(config.amplitude)
    omega_bottom = 2 * np.sqrt(g / length) * np.sin(amp / 2)  # speed at the bottom for that amplitude
    end = float(t[-1])

    def rhs(time, y, push_t0=0.0, push_acc=0.0):
        th, om = y
        u = push_acc * np.sin(np.pi * (time - push_t0) / PUSH_DURATION_S) if push_acc else 0.0
        return np.array([om, -(g / length) * np.sin(th) - c * om + u])

    def bottom(time, y, *args):
        return y[0]

    bottom.terminal = True

    segments = []  # (t_start, t_end, dense solution, push start, push acceleration)

    def run(t0, t1, y0, push_t0=0.0, push_acc=0.0, events=None):
        sol = solve_ivp(rhs, (t0, t1), y0, method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True,
                        args=(push_t0, push_acc), events=events)
        t_stop = float(sol.t[-1])
        segments.append((t0, t_stop, sol.sol, push_t0, push_acc))
        return t_stop, sol.y[:, -1]

    now, state, pushes = 0.0, np.array([amp, 0.0]), []
    next_push = rng.uniform(0.7, 1.3) * config.push_interval_s if config.push_interval_s > 0 else np.inf
    while now < end:
        if next_push >= end:
            run(now, end, state)
            break
        now, state = run(now, next_push, state)
        now, state = run(now, min(end, now + 10 * np.sqrt(length / g)), state, events=bottom)
        target = omega_bottom * rng.uniform(0.85, 1.0)
        if now < end - PUSH_DURATION_S and abs(state[1]) < target:
            acc = np.sign(state[1] or 1.0) * (target - abs(state[1])) * np.pi / (2 * PUSH_DURATION_S)
            pushes.append(now)
            now, state = run(now, now + PUSH_DURATION_S, state, push_t0=now, push_acc=acc)
        next_push = now + rng.uniform(0.7, 1.3) * config.push_interval_s if config.push_interval_s > 0 else np.inf

    theta = np.full_like(t, amp)
    omega = np.zeros_like(t)
    alpha = np.zeros_like(t)
    for t0, t1, sol, push_t0, push_acc in segments:
        sel = (t >= t0) & (t <= t1)
        if not sel.any():
            continue
        th, om = sol(t[sel])
        theta[sel], omega[sel] = th, om
        u = push_acc * np.sin(np.pi * (t[sel] - push_t0) / PUSH_DURATION_S) if push_acc else 0.0
        alpha[sel] = -(g / length) * np.sin(th) - c * om + u
    return Motion(t, np.rad2deg(theta), np.rad2deg(omega), np.rad2deg(alpha), tuple(pushes))


_PROFILES = {"one-direction": one_direction, "swing": swing, "fast": fast}


def make_motion(config: RigConfig, t: np.ndarray, rng: np.random.Generator) -> Motion:
    """The true motion of ``config.profile`` on the grid ``t`` (rest at theta(0) for t < 0)."""
    return _PROFILES[config.profile](config, t, rng)
