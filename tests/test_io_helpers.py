"""A tiny seeded rig generator for the io tests (no dependency on tiltlog.simulate).

Timestamps are whole nanoseconds, so they survive CSV (repr) and MCAP (int ns)
exactly and every input path sees the same floats.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from tiltlog.log import RawChannel

__all__ = ["theta_deg", "make_raw", "sha256"]


def theta_deg(t_s: np.ndarray) -> np.ndarray:
    """The true pendulum angle used by the generator, deg."""
    return 20.0 * np.sin(2 * np.pi * 0.4 * t_s) + 5.0 * np.sin(2 * np.pi * 1.3 * t_s + 0.3)


def _dtheta_dps(t_s):
    return 20.0 * 2 * np.pi * 0.4 * np.cos(2 * np.pi * 0.4 * t_s) + 5.0 * 2 * np.pi * 1.3 * np.cos(
        2 * np.pi * 1.3 * t_s + 0.3)


def _stamps(rate_hz: float, dur_s: float, jitter_ns: int, rng, t0_ns: int) -> np.ndarray:
    n = int(round(dur_s * rate_hz))
    ns = t0_ns + np.round(np.arange(n) * 1e9 / rate_hz).astype(np.int64)
    if jitter_ns:
        ns = ns + rng.integers(-jitter_ns, jitter_ns + 1, n)
    return ns / 1e9


def make_raw(seed: int = 0, dur_s: float = 6.0, rates=None, jitter_ns: int = 0, delay_s: float = 0.3,
             channels=("tilt", "gyro", "encoder", "truth"), t0_ns: int = 0) -> dict[str, RawChannel]:
    """RawChannels of a swinging pendulum: tilt (delayed, 0.1 deg steps), gyro (bias + noise), encoder, truth."""
    rng = np.random.default_rng(seed)
    rates = {"tilt": 75.0, "gyro": 500.0, "encoder": 1000.0, "truth": 1000.0, **(rates or {})}
    out = {}
    for c in channels:
        t = _stamps(rates[c], dur_s, jitter_ns if c != "truth" else 0, rng, t0_ns)
        tr = t - t0_ns / 1e9
        if c == "tilt":
            v = np.round(theta_deg(tr - delay_s), 1)
        elif c == "gyro":
            v = _dtheta_dps(tr) + 0.5 + rng.normal(0.0, 0.3, t.size)
        elif c == "encoder":
            v = np.round(theta_deg(tr) / 0.09) * 0.09
        else:
            v = theta_deg(tr)
        out[c] = RawChannel(c, t, v)
    return out


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
