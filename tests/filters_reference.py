"""Literal per-sample twins of the filters, written straight from the paper's equations.

Plain Python loops over small logs; the fast implementations in
:mod:`tiltlog.filters` must agree with these to 1e-9 deg.  Conventions as in
:mod:`tiltlog.filters.base`: ``x = [theta, b]``, ``theta_k = theta_{k-1} + Ts (u_{k-1} - b_{k-1})``.
"""

from __future__ import annotations

import math

import numpy as np


def model_2state(dt, qa, qb):
    F = np.array([[1.0, -dt], [0.0, 1.0]])
    G = np.array([dt, 0.0])
    Q = np.diag([qa, qb])
    H = np.array([1.0, 0.0])
    return F, G, Q, H


def ref_gyro(tilt, gyro, dt):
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
        th.append(x[0]); bs.append(x[1])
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
            th.append(xp[0]); bs.append(xp[1])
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
        th.append(xp[0]); bs.append(xp[1])
    return np.array(th), np.array(bs)


def ref_augmented(tilt, gyro, dt, A1, qa, qb, N, new=None, p0b=1.0):
    """Augmented-state KF: X_k = [theta_k, b_k, theta_{k-1}, ..., theta_{k-N}], y_k = theta_{k-N}.

    Measurements arriving before sample N refer to times before the log and are not used.
    The past angles start equal to theta_0 with the same (fully correlated) uncertainty;
    they are never measured, so this does not matter.
    """
    n = len(tilt)
    new = np.ones(n, bool) if new is None else new
    d = N + 2
    F = np.zeros((d, d))
    F[0, 0], F[0, 1], F[1, 1] = 1.0, -dt, 1.0
    if N:
        F[2, 0] = 1.0
        for i in range(3, d):
            F[i, i - 1] = 1.0
    G = np.zeros(d); G[0] = dt
    Q = np.zeros((d, d)); Q[0, 0], Q[1, 1] = qa, qb
    H = np.zeros(d); H[0 if N == 0 else d - 1] = 1.0
    x = np.zeros(d); x[0] = tilt[0]; x[2:] = tilt[0]
    P = np.zeros((d, d))
    idx = [0] + list(range(2, d))
    for a in idx:
        for b in idx:
            P[a, b] = A1
    P[1, 1] = p0b
    th, bs = [], []
    for k in range(n):
        if k:
            x = F @ x + G * gyro[k - 1]
            P = F @ P @ F.T + Q
        if new[k] and k >= N:
            S = H @ P @ H + A1
            K = P @ H / S
            x = x + K * (tilt[k] - H @ x)
            P = P - np.outer(K, K) * S
        th.append(x[0]); bs.append(x[1])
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
    I = np.eye(2)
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
            M = I
            for i in range(1, N):
                M = M @ (F @ (I - np.outer(Ks[k - i], H)))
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
        th.append(x[0]); bs.append(x[1])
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
    B = np.zeros((A.shape[0], 1)); B[0, 0] = 1.0
    return A, B


def ref_model(tilt, gyro, dt, sensor, A1, qa, qb, new=None, p0b=1.0):
    """Delayed-horizon KF on the lag-augmented model (ZOH via scipy.signal.cont2discrete), per sample."""
    from scipy.signal import cont2discrete

    n = len(tilt)
    new = np.ones(n, bool) if new is None else new
    N = int(round(sensor.delay_s / dt))
    if sensor.kind == "moving_average":
        return ref_moving_average(tilt, gyro, dt, sensor, A1, qa, qb, new, p0b)
    if sensor.kind == "none":
        return ref_horizon(tilt, gyro, dt, A1, qa, qb, N, new=new, p0b=p0b)
    A, B = lag_model_continuous(sensor)
    d = A.shape[0]
    F, G, _, _, _ = cont2discrete((A, B, np.eye(d), np.zeros((d, 1))), dt, method="zoh")
    G = G[:, 0]
    Q = np.zeros((d, d)); Q[0, 0], Q[1, 1] = qa, qb
    H = np.zeros(d); H[2] = 1.0
    x0 = np.zeros(d); x0[0] = x0[2] = tilt[0]
    v = np.zeros(d); v[0] = v[2] = 1.0
    P = A1 * np.outer(v, v); P[1, 1] = p0b
    x = x0.copy()
    th, bs = [], []
    for k in range(n):
        s = k - N
        if s < 0:
            xp = x0.copy()
            for i in range(k):
                xp = F @ xp + G * gyro[i]
            th.append(xp[0]); bs.append(xp[1])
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
        th.append(xp[0]); bs.append(xp[1])
    return np.array(th), np.array(bs)


def ref_moving_average(tilt, gyro, dt, sensor, A1, qa, qb, new, p0b=1.0):
    """Window reformulation, literally: mean of theta over the window written with the gyro.

    y_k = (1/L) sum_{r<L} theta_{s+r},  theta_{s+r} = theta_s + dt sum_{i=s}^{s+r-1} (u_i - b),
    s = k - N - L + 1; fused at the horizon s as a measurement of theta_s - b dt (L-1)/2.
    """
    n = len(tilt)
    N = int(round(sensor.delay_s / dt))
    L = max(1, int(round(sensor.window_s / dt)))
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
            th.append(tilt[0] + dt * sum(gyro[:k])); bs.append(0.0)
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
        th.append(xp[0]); bs.append(xp[1])
    return np.array(th), np.array(bs)


def ref_updates(d, F, Q, H, R, P_first, gaps):
    """The error-state KF at its update instants, one update at a time (the engine's recursion, literally).

    ``e-_j = F^g e+_{j-1}``, ``P-_j = F^g P+_{j-1} F^gT + sum_{i<g} F^i Q F^iT``, then
    ``K = P- H^T / (H P- H^T + R)``, ``e+ = e- + K (d_j - H e-)``, ``P+ = (I - K H) P-``.
    Returns ``e+_j``, shape (U, dim).
    """
    dim = F.shape[0]
    cache = {}
    out = np.empty((len(d), dim))
    P, e = np.array(P_first, float), np.zeros(dim)
    for j in range(len(d)):
        if j:
            g = int(gaps[j - 1])
            if g not in cache:
                Qs = np.zeros((dim, dim))
                for _ in range(g):
                    Qs = F @ Qs @ F.T + Q
                cache[g] = (np.linalg.matrix_power(F, g), Qs)
            Fg, Qg = cache[g]
            P = Fg @ P @ Fg.T + Qg
            e = Fg @ e
        S = H @ P @ H + R
        K = P @ H / S
        e = e + K * (d[j] - H @ e)
        P = (np.eye(dim) - np.outer(K, H)) @ P
        P = 0.5 * (P + P.T)
        out[j] = e
    return out


def ref_repair_clipped(gyro, dt, rail, m, min_stretch=2):
    """The clipped-gyro repair, one sample at a time: each output reads only the samples so far."""
    n = len(gyro)
    level = rail * (1 - 1e-9)
    out = np.empty(n)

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
        out[k] = value + extra
    return out
