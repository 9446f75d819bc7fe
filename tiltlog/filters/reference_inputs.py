"""Literal per-sample twins of the input corrections, and of a method as ``fuse`` runs it.

The gyro is corrected before any method sees it -- the peaks where it sat on its rail rebuilt
(:func:`ref_rebuild_clipped`), then its own lag undone (:func:`ref_compensate_gyro_lag`), then its
scale divided out (``gyro_scale``) -- and
``model`` also takes the identified dynamic acceleration out of the tilt
(:func:`ref_remove_dynamic_acceleration`). :func:`ref_method` composes them with the per-sample
filters of :mod:`tiltlog.filters.reference` exactly as :func:`tiltlog.filters.run_method` composes
the fast ones: the blueprint ``tiltlog export`` turns into C.
"""

from __future__ import annotations

import math

import numpy as np

from tiltlog.filters import reference as ref
from tiltlog.timebase import to_samples, to_samples_dt

__all__ = ["ref_rebuild_clipped", "ref_rebuild_clipped_parts", "ref_compensate_gyro_lag",
           "ref_remove_dynamic_acceleration", "ref_method"]


def ref_rebuild_clipped(gyro, dt, rail, m, min_stretch=2):
    """The clipped-gyro rebuild, one sample at a time: the rebuilt rate plus its integral corrections."""
    rate, extra = ref_rebuild_clipped_parts(gyro, dt, rail, m, min_stretch)
    return rate + extra


def ref_rebuild_clipped_parts(gyro, dt, rail, m, min_stretch=2):
    """The clipped-gyro rebuild, one sample at a time: each output reads only the samples so far.

    Returns the rebuilt rate and the end-of-stretch integral corrections, shape (n,) each
    (:func:`tiltlog.filters.inputs.rebuild_clipped_gyro_parts`).
    """
    n = len(gyro)
    level = rail * (1 - 1e-9)
    out = np.empty(n)
    corr = np.zeros(n)

    def cap(tau, s1, s2, d):
        if not (d > 0) or (s1 <= 0 and s2 <= 0):
            return 0.0
        x = min(max(tau / d, 0.0), 1.0)
        return max(d * (s1 * (x**3 - 2 * x**2 + x) - s2 * (x**3 - x**2)), 0.0)

    def harmonic(tau, s1, w):
        if not (s1 > 0 and w > 0):
            return 0.0
        wt = min(max(w * tau, 0.0), 2 * math.atan2(s1, rail * w))
        return max(rail * math.cos(wt) + s1 / w * math.sin(wt) - rail, 0.0)

    def omega_of(slope, d):
        # bisection on cot(w d / 2) = rail w / slope, w in (0, pi / d)
        if not (slope > 0 and d > 0):
            return math.nan
        lo, hi = 1e-9 * math.pi / d, (1 - 1e-9) * math.pi / d
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if 1 / math.tan(mid * d / 2) - rail * mid / slope > 0:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    def crossing(below, slope):
        return min(dt, below / slope) if slope > 0 else dt / 2

    state = {sign: dict(on=False, skip=False, a=0, s1=0.0, t_in=0.0, taus=[], used=[], wait=False, b=0)
             for sign in (1.0, -1.0)}
    omega = math.nan
    hist = []                                      # the samples seen so far
    for k in range(n):
        hist.append(float(gyro[k]))
        value = hist[k]
        extra = 0.0
        for sign in (1.0, -1.0):                   # first: stretches waiting for their exit slope
            st = state[sign]
            if not st["wait"]:
                continue
            s1, b = st["s1"], st["b"]
            s2 = None
            if sign * hist[k] >= level:
                s2 = s1
            elif k == b + m:
                s2 = max(0.0, (sign * hist[b] - sign * hist[k]) / (m * dt))
            if s2 is not None:
                d = (b - st["a"] + 1) * dt - st["t_in"] - crossing(rail - sign * hist[b], s2)
                extra += sign * sum(cap(t, s1, s2, d) - u for t, u in zip(st["taus"], st["used"]))
                w = omega_of(0.5 * (s1 + s2), d)
                if math.isfinite(w) and d >= min_stretch * m * dt:
                    omega = w
                st["wait"] = False
        for sign in (1.0, -1.0):                   # then: the rails
            st = state[sign]
            if sign * hist[k] >= level:
                if not st["on"]:
                    st.update(on=True, a=k, skip=(k == 0), taus=[], used=[])
                    if k > 0:
                        win = [sign * hist[i] for i in range(k - 1 - m, k)] if k - 1 - m >= 0 else None
                        ok = win is not None and all(v < level for v in win)
                        st["s1"] = max(0.0, (win[-1] - win[0]) / (m * dt)) if ok else 0.0
                        st["t_in"] = crossing(rail - sign * hist[k - 1], st["s1"])
                        st["omega"] = omega
                if not st["skip"]:
                    tau = (k - st["a"] + 1) * dt - st["t_in"]
                    u = harmonic(tau, st["s1"], st["omega"])
                    st["taus"].append(tau)
                    st["used"].append(u)
                    value = sign * (rail + u)
            elif st["on"]:
                st["on"] = False
                if not st["skip"]:
                    st.update(wait=True, b=k)
        out[k] = value
        corr[k] = extra
    return out, corr


def ref_compensate_gyro_lag(rate, dt, lag_s):
    """Undo a first-order gyro lag, one sample at a time: ``u_k = g_k + (lag_s / dt) (g_k - g_{k-1})``."""
    out = []
    for k in range(len(rate)):
        out.append(rate[k] + (lag_s / dt) * (rate[k] - rate[k - 1]) if k and lag_s > 0 else float(rate[k]))
    return np.array(out)


def ref_remove_dynamic_acceleration(tilt, rate, dt, sensor):
    """``tilt - accel_s2 * (lag * delay)(rate')``, one sample at a time.

    ``rate'`` is the backward difference (0 at the first sample); the lag is the bilinear transform
    of the sensor's (moving average: the mean of the last L values, at rest before), the delay
    ``round(delay_s / dt)`` samples; everything starts at rest at 0.
    """
    from scipy import signal

    n = len(tilt)
    if sensor is None or sensor.accel_s2 <= 0:
        return np.array(tilt, float)
    acc = [0.0] + [(rate[k] - rate[k - 1]) / dt for k in range(1, n)]
    fs = 1.0 / dt
    if sensor.kind == "first_order":
        b, a = signal.bilinear([1.0], [sensor.tau_s, 1.0], fs)
    elif sensor.kind == "second_order":
        w0 = 2 * math.pi * sensor.f0_hz
        b, a = signal.bilinear([w0 * w0], [1.0, 2 * sensor.zeta * w0, w0 * w0], fs)
    else:
        b = a = None
    lagged = []
    for k in range(n):
        if sensor.kind == "moving_average":
            L = max(1, to_samples(sensor.window_s, fs))
            lagged.append(sum(acc[i] if i >= 0 else 0.0 for i in range(k - L + 1, k + 1)) / L)
        elif b is not None:   # a_0 y_k = sum b_i x_{k-i} - sum_{i>0} a_i y_{k-i}, at rest before
            y = sum(b[i] * acc[k - i] for i in range(len(b)) if k - i >= 0)
            y -= sum(a[i] * lagged[k - i] for i in range(1, len(a)) if k - i >= 0)
            lagged.append(y / a[0])
        else:
            lagged.append(acc[k])
    nd = to_samples(sensor.delay_s, fs)
    return np.array([tilt[k] - sensor.accel_s2 * (lagged[k - nd] if k >= nd else 0.0) for k in range(n)])


def ref_method(name, tilt, gyro, new, dt, params, sensor=None, slope_window_s=0.03):
    """Method ``name`` as :func:`tiltlog.filters.run_method` runs it, per sample: ``theta_deg``.

    Parameters
    ----------
    name : str
        Any method but ``tilt``.
    tilt, gyro, new : array_like
        Tilt (deg), gyro (deg/s) and the fresh-tilt mask on the base-rate grid, shape (n,).
    dt : float
        Sample period, s.
    params : FilterParams
        The resolved parameters.
    sensor : SensorModel or None
        The identified sensor (``model`` only).
    """
    p = params
    gyro = np.asarray(gyro, float)
    tilt = np.asarray(tilt, float)
    new = np.asarray(new, bool)
    corr = np.zeros(len(gyro))
    if math.isfinite(p.gyro_range_dps):
        gyro, corr = ref_rebuild_clipped_parts(gyro, dt, p.gyro_range_dps, max(2, to_samples_dt(slope_window_s, dt)))
    rate = ref_compensate_gyro_lag(gyro, dt, p.gyro_lag_s)
    u = rate + corr
    if p.gyro_scale != 1.0:   # the reading is scale x rate: each sample divided by it
        rate = np.array([r / p.gyro_scale for r in rate])
        u = np.array([v / p.gyro_scale for v in u])
    N = p.delay_samples
    kf = (p.A1_deg2, p.q_angle_deg2, p.q_bias_dps2)
    if name == "gyro":
        return ref.ref_gyro(tilt, u, dt)
    if name == "cf":
        return ref.ref_cf(tilt, u, dt, p.beta_rad_s, N)
    if name == "kf":
        return ref.ref_kf(tilt, u, dt, *kf, new=new, p0b=p.p0_bias_dps2)[0]
    if name == "mkf":
        return ref.ref_mkf(tilt, u, dt, *kf, N, A2=p.A2_deg2, new=new, p0b=p.p0_bias_dps2)[0]
    if name == "paper":
        return ref.ref_paper(tilt, u, dt, p.beta_rad_s, *kf, N, A2=p.A2_deg2, p0b=p.p0_bias_dps2)[0]
    if name == "horizon":
        return ref.ref_horizon(tilt, u, dt, *kf, N, new=new, p0b=p.p0_bias_dps2)[0]
    if name == "model":
        tilt = ref_remove_dynamic_acceleration(tilt, rate, dt, sensor)
        return ref.ref_model(tilt, u, dt, sensor, *kf, new=new, p0b=p.p0_bias_dps2)[0]
    raise ValueError(f"no per-sample reference for method {name!r}")
