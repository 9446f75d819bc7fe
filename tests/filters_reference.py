"""Test-only per-sample twins: the augmented-state KF (an analytic cross-check of the delayed horizon)
and the engine's update recursion. The per-method references ship in :mod:`tiltlog.filters.reference`."""

from __future__ import annotations

import numpy as np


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
    G = np.zeros(d)
    G[0] = dt
    Q = np.zeros((d, d))
    Q[0, 0], Q[1, 1] = qa, qb
    H = np.zeros(d)
    H[0 if N == 0 else d - 1] = 1.0
    x = np.zeros(d)
    x[0] = tilt[0]
    x[2:] = tilt[0]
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
        th.append(x[0])
        bs.append(x[1])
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
