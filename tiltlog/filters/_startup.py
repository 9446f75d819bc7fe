"""The start-up window of a periodic-gap KF by the exact blocked scan, stopped at a proven gain switch.

The closed-form transient (:func:`tiltlog.filters._transient.transient`) evaluates the exact
filter as the periodic steady-state (reference) filter plus a correction, update by update, until
:class:`~tiltlog.filters._transient.GainSwitch` proves that the remaining gain differences change
no output by more than ``DROP_TOL``.  The bound needs only three quantities at the candidate
switch update ``J = n p`` (a period boundary):

* ``Phi_J = Phi_per^n``,
* ``X_J = D0 (I + O_J D0)^-1`` with ``O_J = sum_{m<n} Phi_per^mT O_per Phi_per^m`` and
  ``O_per = sum_r Psi_r^T H^T H Psi_r / Sb_r`` (the observability sum of the module
  docstring of :mod:`tiltlog.filters._transient`, summed per period),
* ``delta_J``, the exact prior error state at ``J`` minus the reference one.

The first two follow for any ``n`` from a binary-powering table of ``(Phi_per^(2^k), O_(2^k))``
(``O_(a+b) = O_a + Phi_per^aT O_b Phi_per^a``), so the switch update is found *before* any
per-update work: the smallest ``n`` whose bound with ``delta = 0`` is below ``DROP_TOL / 4``.
The exact filter on ``[0, J)`` is then the blocked associative scan of
:mod:`tiltlog.filters._irregular` (exact, no approximation), which also gives ``delta_J``;
the bound is re-checked with it (when it fails, :func:`scan_until_switch` returns None and
the caller runs the closed-form window).
"""

from __future__ import annotations

import numpy as np

from tiltlog.filters._irregular import irregular_updates
from tiltlog.filters._transient import DROP_TOL

__all__ = ["switch_blocks", "scan_until_switch"]


def _powers_table(Phi_per, O_per, nmax):
    """``[(Phi_per^(2^k), O_(2^k))]`` for ``2^k <= nmax``."""
    table = [(np.asarray(Phi_per, dtype=float), np.asarray(O_per, dtype=float))]
    while 2 ** len(table) <= nmax:
        A, Ob = table[-1]
        O2 = Ob + A.T @ Ob @ A
        table.append((A @ A, 0.5 * (O2 + O2.T)))
    return table


def _at(table, n, dim):
    """``(Phi_per^n, O_n)`` from the binary-powering table."""
    A, Ob = np.eye(dim), np.zeros((dim, dim))
    k = 0
    while n:
        if n & 1:
            Ak, Ok = table[k]
            Ob = Ob + A.T @ Ok @ A             # the earlier run first: O_(a+b) = O_a + Phi^aT O_b Phi^a
            A = Ak @ A
        n >>= 1
        k += 1
    return A, 0.5 * (Ob + Ob.T)


def _x(D0, Ob):
    X = D0 @ np.linalg.inv(np.eye(D0.shape[0]) + Ob @ D0)
    return 0.5 * (X + X.T)


def switch_blocks(switch, Phi_per, O_per, D0, nmax):
    """Smallest number of periods ``n < nmax`` whose gain-switch bound (with ``delta = 0``) is below
    ``DROP_TOL / 4``, with ``Phi_per^n`` and ``X`` there; ``None`` when there is none."""
    dim = D0.shape[0]
    if nmax < 2:
        return None
    table = _powers_table(Phi_per, O_per, nmax)
    zero = np.zeros(dim)

    def ok(n):
        A, Ob = _at(table, n, dim)
        X = _x(D0, Ob)
        return switch.bound(A, X, zero) < DROP_TOL / 4, A, X

    hi = 1
    while True:                               # exponential search, then bisection
        passed, A, X = ok(hi)
        if passed:
            break
        if hi >= nmax - 1:
            return None
        hi = min(2 * hi, nmax - 1)
    best = (hi, A, X)
    lo = hi // 2                              # ok(lo) failed (or lo == 0)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        passed, A, X = ok(mid)
        if passed:
            hi, best = mid, (mid, A, X)
        else:
            lo = mid
    return best


def scan_until_switch(d, F, Q, H, R, P_first, ref, Psi, switch, pat, steady_post, nmax):
    """Exact posterior error states on ``[0, J)`` and the prior correction ``delta_J`` at the switch.

    Parameters
    ----------
    d : numpy.ndarray
        Measurement deviations at the updates, shape (U,); the filter starts from a zero prior state.
    F, Q, H, R, P_first
        The filter (see :func:`tiltlog.filters._engine.kalman_updates`).
    ref : dict
        :func:`tiltlog.filters._periodic.periodic_reference` of ``pat``.
    Psi : list of numpy.ndarray
        Prior closed-loop products over one period (``Psi[p] = Phi_per``).
    switch : GainSwitch
    pat : numpy.ndarray
        The repeating gap pattern (length p).
    steady_post : callable
        ``steady_post(n)``: the reference filter's posterior error state at update ``n p - 1``.
    nmax : int
        Periods searched: the switch must come before ``min(nmax, U // p)`` (the closed-form
        window, :func:`~tiltlog.filters._transient.transient_length`).

    Returns
    -------
    tuple or None
        ``(e_post, delta)`` with ``e_post`` of shape (J, dim); None when no switch is proven before
        ``nmax`` periods (or the end of the log).
    """
    U, p, dim = d.shape[0], len(pat), P_first.shape[0]
    D0 = P_first - ref["P"][0]
    O_per = np.zeros((dim, dim))
    for r in range(p):
        h = H @ Psi[r]
        O_per += np.outer(h, h) / ref["S"][r]
    nmax = min(nmax, U // p)
    found = switch_blocks(switch, Psi[p], O_per, D0, nmax)
    while found is not None:
        n, A, X = found
        J = n * p
        gaps = np.tile(np.asarray(pat, dtype=np.int64), n)[:J - 1]
        block = p * max(1, round(max(16.0, J ** (1 / 3)) / p))     # whole periods: every block step has one gap
        e_post = irregular_updates(d[:J], F, Q, H, R, P_first, gaps, block=block)
        Fg_last = ref["Fg"][p - 1]
        delta = Fg_last @ (e_post[J - 1] - steady_post(n))
        if switch.bound(A, X, delta) < DROP_TOL:
            return e_post, delta
        if 2 * n >= nmax:
            return None
        found = _retry(switch, Psi[p], O_per, D0, 2 * n)
    return None


def _retry(switch, Phi_per, O_per, D0, n):
    """``(n, Phi_per^n, X_n)`` for a later candidate (the bound with the measured delta failed)."""
    dim = D0.shape[0]
    A, Ob = _at(_powers_table(Phi_per, O_per, n), n, dim)
    return n, A, _x(D0, Ob)
