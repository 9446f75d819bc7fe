"""The tilt sensor model "lag plus pure delay" shared by sysid (which fits it) and filters (which use it).

The sensor output is ``y(t) = (h * theta)(t - delay_s)`` where ``h`` is one of

* ``first_order``:     H(s) = 1 / (1 + s tau)                       params: ``tau_s``
* ``second_order``:    H(s) = w0^2 / (s^2 + 2 zeta w0 s + w0^2)     params: ``f0_hz``, ``zeta``
* ``moving_average``:  boxcar (mean) over a window of ``window_s``  params: ``window_s``
* ``none``:            H = 1 (a pure delay)

An accelerometer-based sensor at a distance ``r`` from the pivot also sees the tangential
acceleration: its tilt is ``theta + (r / g) theta''`` for small angles, a real zero-phase factor
``1 - accel_s2 (2 pi f)^2`` on the response with ``accel_s2 = r / g`` (s^2). It is part of the
model (``accel_s2``, 0 when not identified) but not of the lag: bandwidth and group delay are the
lag's.

``delay_s`` is the *pure* delay (the model's delay term). The *group delay at low
frequency* is ``delay_s + lag group delay`` (what a cross-correlation sees):
``tau_s`` for first order, ``zeta / (pi f0_hz)`` for second order, ``window_s / 2``
for a moving average.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from tiltlog.timebase import to_samples

__all__ = ["SensorModel", "MODEL_KINDS"]

MODEL_KINDS = ("first_order", "second_order", "moving_average", "none")


@dataclass(frozen=True)
class SensorModel:
    """Lag-plus-delay model of the tilt sensor.

    Attributes
    ----------
    kind : str
        One of :data:`MODEL_KINDS`.
    delay_s : float
        Pure delay in seconds.
    tau_s : float
        First-order time constant (``first_order`` only).
    f0_hz, zeta : float
        Natural frequency and damping (``second_order`` only).
    window_s : float
        Boxcar window length (``moving_average`` only).
    accel_s2 : float
        Dynamic-acceleration term ``r / g`` in s^2 (the accelerometer's distance from the pivot over
        gravity); 0 when not modelled.
    """

    kind: str
    delay_s: float = 0.0
    tau_s: float = float("nan")
    f0_hz: float = float("nan")
    zeta: float = float("nan")
    window_s: float = float("nan")
    accel_s2: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in MODEL_KINDS:
            raise ValueError(f"unknown sensor model kind {self.kind!r}; expected one of {MODEL_KINDS}")

    def lag_response(self, f_hz: np.ndarray) -> np.ndarray:
        """Complex frequency response of the lag alone (no pure delay) at ``f_hz``."""
        f = np.asarray(f_hz, dtype=float)
        s = 2j * np.pi * f
        if self.kind == "first_order":
            return 1.0 / (1.0 + s * self.tau_s)
        if self.kind == "second_order":
            w0 = 2 * np.pi * self.f0_hz
            return w0**2 / (s**2 + 2 * self.zeta * w0 * s + w0**2)
        if self.kind == "moving_average":
            w = self.window_s
            return np.exp(-1j * np.pi * f * w) * np.sinc(f * w)
        return np.ones_like(s)

    def response(self, f_hz: np.ndarray) -> np.ndarray:
        """Complex frequency response of lag, pure delay and acceleration term at ``f_hz``."""
        f = np.asarray(f_hz, dtype=float)
        accel = 1.0 - self.accel_s2 * (2 * np.pi * f) ** 2
        return accel * self.lag_response(f) * np.exp(-2j * np.pi * f * self.delay_s)

    @property
    def lever_arm_m(self) -> float:
        """The accelerometer's distance from the pivot implied by ``accel_s2`` (standard gravity)."""
        return float(self.accel_s2 * 9.80665)

    def apply(self, x: np.ndarray, sample_rate_hz: float) -> np.ndarray:
        """Pass a signal sampled at ``sample_rate_hz`` through the lag and the pure delay, causally.

        The lag is discretised with the bilinear transform (moving average: a boxcar of the
        window's length in samples); the pure delay is rounded to whole samples; the filter
        starts at rest at the first value. The acceleration term is not applied.
        """
        from scipy import signal

        fs = float(sample_rate_hz)
        x = np.asarray(x, dtype=float)
        if x.size == 0:
            return x.copy()
        if self.kind == "first_order":
            b, a = signal.bilinear([1.0], [self.tau_s, 1.0], fs)
        elif self.kind == "second_order":
            w0 = 2 * np.pi * self.f0_hz
            b, a = signal.bilinear([w0 * w0], [1.0, 2 * self.zeta * w0, w0 * w0], fs)
        elif self.kind == "moving_average":
            # a running sum, O(n) for any window (an L-tap FIR would be O(n L)); at rest before x[0]
            L = max(1, to_samples(self.window_s, fs))
            c = np.cumsum(np.concatenate([np.full(L, x[0]), x]))
            y = (c[L:] - c[:-L]) / L
            b = a = None
        else:
            b, a = np.array([1.0]), np.array([1.0])
        if b is None:
            pass
        elif len(a) > 1 or len(b) > 1:
            y = signal.lfilter(b, a, x, zi=signal.lfilter_zi(b, a) * x[0])[0]
        else:
            y = x.copy()
        n = to_samples(self.delay_s, fs)
        if n > 0:
            y = np.concatenate([np.full(min(n, y.size), y[0]), y[: max(y.size - n, 0)]])
        return y

    @property
    def lag_group_delay_s(self) -> float:
        """Group delay of the lag alone at zero frequency, in seconds."""
        if self.kind == "first_order":
            return float(self.tau_s)
        if self.kind == "second_order":
            return float(self.zeta / (math.pi * self.f0_hz))
        if self.kind == "moving_average":
            return float(self.window_s / 2.0)
        return 0.0

    @property
    def group_delay_s(self) -> float:
        """Group delay at low frequency: pure delay plus the lag's own group delay, in seconds."""
        return float(self.delay_s + self.lag_group_delay_s)

    @property
    def bandwidth_hz(self) -> float:
        """The -3 dB frequency of the lag in Hz (inf for ``none``)."""
        if self.kind == "first_order":
            return float(1.0 / (2 * math.pi * self.tau_s))
        if self.kind == "second_order":
            z2 = self.zeta**2
            return float(self.f0_hz * math.sqrt(1 - 2 * z2 + math.sqrt((1 - 2 * z2) ** 2 + 1)))
        if self.kind == "moving_average":
            # |sinc(f W)| = 1/sqrt(2) at f W = 0.442946...
            return float(0.4429462 / self.window_s)
        return float("inf")

    def params(self) -> dict[str, float]:
        """The parameters that matter for this kind (for tables, JSON and params.toml)."""
        keys = {
            "first_order": ("tau_s",),
            "second_order": ("f0_hz", "zeta"),
            "moving_average": ("window_s",),
            "none": (),
        }[self.kind]
        return {k: float(getattr(self, k)) for k in keys}

    def to_dict(self) -> dict[str, Any]:
        """``{"kind": ..., "delay_s": ..., <params>, "accel_s2": ...}``."""
        return {"kind": self.kind, "delay_s": float(self.delay_s), **self.params(), "accel_s2": float(self.accel_s2)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SensorModel:
        """Inverse of :meth:`to_dict` (extra keys are ignored only if they are known derived figures)."""
        known = {"kind", "delay_s", "tau_s", "f0_hz", "zeta", "window_s", "accel_s2"}
        kwargs: dict[str, Any] = {k: (v if k == "kind" else float(v)) for k, v in d.items() if k in known}
        return cls(**kwargs)
