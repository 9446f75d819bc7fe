"""Literal per-sample twins of the filters, written straight from the paper's equations.

One plain function per method, one sample at a time: the form a person ports to a
microcontroller (``tiltlog export`` generates its C from these), and the oracle of the tests --
the fast implementations in :mod:`tiltlog.filters` agree with them to 1e-9 deg. Plain Python
loops, meant for short logs. Conventions as in :mod:`tiltlog.filters.base`: ``x = [theta, b]``,
``theta_k = theta_{k-1} + Ts (u_{k-1} - b_{k-1})``; every function takes ``(tilt, gyro, dt, ...)``
in deg, deg/s and s, and the Kalman-type ones return ``(theta_deg, bias_dps)``. The input
corrections (clipped-gyro rebuild, gyro-lag compensation, dynamic acceleration) and their
composition with a method as ``fuse`` runs it are in :mod:`tiltlog.filters.reference_inputs`.
"""

from __future__ import annotations

import math

import numpy as np

from tiltlog.timebase import to_samples_dt

__all__ = ["model_2state", "ref_gyro", "ref_cf", "ref_kf", "ref_horizon", "ref_mkf", "ref_paper",
           "lag_model_continuous", "ref_model", "ref_moving_average"]


def model_2state(dt, qa, qb):
    """The angle-bias model (eq. 24-25): ``(F, G, Q, H)``."""
    F = np.array([[1.0, -dt], [0.0, 1.0]])
    G = np.array([dt, 0.0])
    Q = np.diag([qa, qb])
    H = np.array([1.0, 0.0])
    return F, G, Q, H


def ref_gyro(tilt, gyro, dt):
    """The gyro integrated from the first tilt sample."""
    out = [tilt[0]]
    for k in range(1, len(tilt)):
        out.append(out[-1] + dt * gyro[k - 1])
    return np.array(out)


def ref_cf(tilt, gyro, dt, beta, N):
    """Eq. 34-35 per sample: bilinear low-pass of (tilt - delayed gyro integral) plus the integral."""
    n = len(tilt)
    g = [0.0]
    for k in range(1, n):
        g.append(g[-1] + dt * gyro[k - 1])
    gd = [g[k - N] if k >= N else 0.0 for k in range(n)]
    c = beta * dt / 2
    out, low, prev_in = [], None, None
    for k in range(n):
        din = tilt[k] - gd[k]
        if low is None:
            low = din
        else:
            # Tustin: (1+c) y_k = (1-c) y_{k-1} + c (x_k + x_{k-1})
            low = ((1 - c) * low + c * (din + prev_in)) / (1 + c)
        prev_in = din
        out.append(gd[k] + low)
    return np.array(out)


def ref_kf(tilt, gyro, dt, A1, qa, qb, new=None, p0b=1.0):
    """Eq. 5-9: predict, then correct with every new tilt sample as a measurement of theta_k."""
    n = len(tilt)
    new = np.ones(n, bool) if new is None else new
    F, G, Q, H = model_2state(dt, qa, qb)
    x = np.array([tilt[0], 0.0])
    P = np.diag([A1, p0b])
    th, bs = [], []
    for k in range(n):
        if k:
            x = F @ x + G * gyro[k - 1]
            P = F @ P @ F.T + Q
        if new[k]:
            S = H @ P @ H + A1
            K = P @ H / S
            x = x + K * (tilt[k] - H @ x)
            P = (np.eye(2) - np.outer(K, H)) @ P
        th.append(x[0])
        bs.append(x[1])
    return np.array(th), np.array(bs)


def ref_horizon(tilt, gyro, dt, A1, qa, qb, N, new=None, p0b=1.0):
    """Delayed horizon: a KF at s = k - N fusing the tilt that arrives at k, then N predictions."""
    n = len(tilt)
    new = np.ones(n, bool) if new is None else new
    F, G, Q, H = model_2state(dt, qa, qb)
    x = np.array([tilt[0], 0.0])
    P = np.diag([A1, p0b])
    th, bs = [], []
    for k in range(n):
        s = k - N
        if s < 0:
            # nothing of the log's span has arrived: predict the initial state to k
            xp = np.array([tilt[0], 0.0])
            for i in range(k):
                xp = F @ xp + G * gyro[i]
            th.append(xp[0])
            bs.append(xp[1])
            continue
        if s > 0:
            x = F @ x + G * gyro[s - 1]
            P = F @ P @ F.T + Q
        if new[k]:
            S = H @ P @ H + A1
            K = P @ H / S
            x = x + K * (tilt[k] - H @ x)
            P = (np.eye(2) - np.outer(K, H)) @ P
        xp = x.copy()
        for i in range(s, k):
            xp = F @ xp + G * gyro[i]
        th.append(xp[0])
        bs.append(xp[1])
    return np.array(th), np.array(bs)



def ref_mkf(y, gyro, dt, A1, qa, qb, N, A2=math.inf, new=None, p0b=1.0):
    """Modified KF, eq. 30-33 (Larsen), per sample.

    Update instants k = N, 2N, ...: the sample y_k measures theta_{k-N}:
    dx = M F K_{k-N} (y_k - H x_{k-N}),  M = prod_{i=1}^{N-1} F (I - K_{k-i} H),
    K_{k-N} = P_{k-N} H^T / S,  S = H P_{k-N} H^T + A1  (P_{k-N}, x_{k-N}: held at k-N),
    P_k <- P_k - M F K S K^T F^T M^T.
    Every other sample (finite A2 only) is a normal KF update of theta_k with variance A2.
    N = 0 is the standard KF (eq. 5-9) on the samples marked new.
    """
    if N == 0:
        return ref_kf(y, gyro, dt, A1, qa, qb, new=new, p0b=p0b)
    n = len(y)
    F, G, Q, H = model_2state(dt, qa, qb)
    eye = np.eye(2)
    x = np.array([y[0], 0.0])
    P = np.diag([A1, p0b])
    xs, Ps, Ks = {}, {}, {}
    th, bs = [], []
    for k in range(n):
        if k:
            x = F @ x + G * gyro[k - 1]
            P = F @ P @ F.T + Q
        Ks[k] = np.zeros(2)
        if k >= N and k % N == 0:
            Pd, xd = Ps[k - N], xs[k - N]
            S = H @ Pd @ H + A1
            Kd = Pd @ H / S
            M = eye
            for i in range(1, N):
                M = M @ (F @ (eye - np.outer(Ks[k - i], H)))
            MFK = M @ F @ Kd
            x = x + MFK * (y[k] - H @ xd)
            P = P - np.outer(MFK, MFK) * S
        elif math.isfinite(A2):
            S = H @ P @ H + A2
            K = P @ H / S
            x = x + K * (y[k] - H @ x)
            P = P - np.outer(K, K) * S
            Ks[k] = K
        xs[k], Ps[k] = x.copy(), P.copy()
        th.append(x[0])
        bs.append(x[1])
    return np.array(th), np.array(bs)


def ref_paper(tilt, gyro, dt, beta, A1, qa, qb, N, A2=math.inf, p0b=1.0):
    """Fig. 9: the complementary pre-filter's output is the modified KF's measurement."""
    y = ref_cf(tilt, gyro, dt, beta, N)
    return ref_mkf(y, gyro, dt, A1, qa, qb, N, A2=A2, new=np.ones(len(y), bool), p0b=p0b)


def lag_model_continuous(sensor):
    """Continuous augmented model (A, B) for [theta, b, z(, z')] -- eq. 16 with the lag appended."""
    if sensor.kind == "first_order":
        t = sensor.tau_s
        A = np.array([[0, -1, 0], [0, 0, 0], [1 / t, 0, -1 / t]], float)
    else:
        w0, z = 2 * math.pi * sensor.f0_hz, sensor.zeta
        A = np.array([[0, -1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [w0 ** 2, 0, -w0 ** 2, -2 * z * w0]], float)
    B = np.zeros((A.shape[0], 1))
    B[0, 0] = 1.0
    return A, B


def ref_model(tilt, gyro, dt, sensor, A1, qa, qb, new=None, p0b=1.0):
    """Delayed-horizon KF on the lag-augmented model (ZOH via scipy.signal.cont2discrete), per sample."""
    from scipy.signal import cont2discrete

    n = len(tilt)
    new = np.ones(n, bool) if new is None else new
    N = to_samples_dt(sensor.delay_s, dt)
    if sensor.kind == "moving_average":
        return ref_moving_average(tilt, gyro, dt, sensor, A1, qa, qb, new, p0b)
    if sensor.kind == "none":
        return ref_horizon(tilt, gyro, dt, A1, qa, qb, N, new=new, p0b=p0b)
    A, B = lag_model_continuous(sensor)
    d = A.shape[0]
    F, G, _, _, _ = cont2discrete((A, B, np.eye(d), np.zeros((d, 1))), dt, method="zoh")
    G = G[:, 0]
    Q = np.zeros((d, d))
    Q[0, 0], Q[1, 1] = qa, qb
    H = np.zeros(d)
    H[2] = 1.0
    x0 = np.zeros(d)
    x0[0] = x0[2] = tilt[0]
    v = np.zeros(d)
    v[0] = v[2] = 1.0
    P = A1 * np.outer(v, v)
    P[1, 1] = p0b
    x = x0.copy()
    th, bs = [], []
    for k in range(n):
        s = k - N
        if s < 0:
            xp = x0.copy()
            for i in range(k):
                xp = F @ xp + G * gyro[i]
            th.append(xp[0])
            bs.append(xp[1])
            continue
        if s > 0:
            x = F @ x + G * gyro[s - 1]
            P = F @ P @ F.T + Q
        if new[k]:
            S = H @ P @ H + A1
            K = P @ H / S
            x = x + K * (tilt[k] - H @ x)
            P = P - np.outer(K, K) * S
        xp = x.copy()
        for i in range(s, k):
            xp = F @ xp + G * gyro[i]
        th.append(xp[0])
        bs.append(xp[1])
    return np.array(th), np.array(bs)


def ref_moving_average(tilt, gyro, dt, sensor, A1, qa, qb, new, p0b=1.0):
    """Window reformulation, literally: mean of theta over the window written with the gyro.

    y_k = (1/L) sum_{r<L} theta_{s+r},  theta_{s+r} = theta_s + dt sum_{i=s}^{s+r-1} (u_i - b),
    s = k - N - L + 1; fused at the horizon s as a measurement of theta_s - b dt (L-1)/2.
    """
    n = len(tilt)
    N = to_samples_dt(sensor.delay_s, dt)
    L = max(1, to_samples_dt(sensor.window_s, dt))
    Nh = N + L - 1
    yp = np.array(tilt, float)
    for k in range(Nh, n):
        s = k - Nh
        acc = 0.0
        for r in range(L):
            for i in range(s, s + r):
                acc += dt * gyro[i]
        yp[k] = tilt[k] - acc / L
    F, G, Q, _ = model_2state(dt, qa, qb)
    H = np.array([1.0, -dt * (L - 1) / 2])
    R = A1 + qa * (L - 1) * (2 * L - 1) / (6 * L)
    x = np.array([tilt[0], 0.0])
    P = np.diag([A1, p0b])
    th, bs = [], []
    for k in range(n):
        s = k - Nh
        if s < 0:
            th.append(tilt[0] + dt * sum(gyro[:k]))
            bs.append(0.0)
            continue
        if s > 0:
            x = F @ x + G * gyro[s - 1]
            P = F @ P @ F.T + Q
        if new[k]:
            S = H @ P @ H + R
            K = P @ H / S
            x = x + K * (yp[k] - H @ x)
            P = P - np.outer(K, K) * S
        xp = x.copy()
        for i in range(s, k):
            xp = F @ xp + G * gyro[i]
        th.append(xp[0])
        bs.append(xp[1])
    return np.array(th), np.array(bs)

