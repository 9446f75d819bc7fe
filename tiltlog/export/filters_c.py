"""C blocks for the filter cores, from the per-sample references in :mod:`tiltlog.filters.reference`.

Each block reads ``u`` (the corrected gyro, deg/s), ``y`` (the tilt, deg), ``tilt_new`` and ``first``
and leaves the estimate in ``out``; ``paper`` chains :func:`cf_block` (writing ``y``) into
:func:`mkf_block`. Every Kalman-type block runs its covariance recursion in C (2-4 states), so no
gain table is baked and the code is exact for any pattern of fresh tilt samples.
"""

from __future__ import annotations

import numpy as np

from tiltlog.export.cgen import Block, Const, Field

__all__ = ["gyro_block", "cf_block", "horizon_block", "mkf_block"]


def gyro_block() -> Block:
    """``tilt_0 + Ts sum_{i<k} u_i`` (ref_gyro), the sum compensated (Kahan) so float does not drift with it."""
    step = r"""
    /* --- integrated gyro (ref_gyro); compensated sum (do not build with -ffast-math) */
    if (first) { f->gy_tilt0 = y; f->gy_sum = 0.0; f->gy_c = 0.0; }
    else {
        $T a = f->gy_uprev - f->gy_c, t = f->gy_sum + a;
        f->gy_c = (t - f->gy_sum) - a;
        f->gy_sum = t;
    }
    out = f->gy_tilt0 + TL_DT_S * f->gy_sum;
    f->gy_uprev = u;
"""
    fields = (Field("real", "gy_tilt0", (), 1, "first tilt sample, deg"),
              Field("real", "gy_sum", (), 1, "sum of the gyro samples so far, deg/s"),
              Field("real", "gy_c", (), 1, "its compensation term"),
              Field("real", "gy_uprev", (), 1, "previous gyro sample, deg/s"))
    return Block("gyro", fields, (), step, ops=7, ops_note="gyro integral ~7")


def cf_block(beta_rad_s: float, dt_s: float, N: int, sources: dict, final: bool) -> Block:
    """Complementary filter, eq. 34-35 (ref_cf): output in ``out`` (``final``) or ``y`` (paper's pre-filter).

    ``ref_cf`` is ``gd + LP(y - gd)`` with ``gd`` the gyro integral delayed by N. Written as
    ``LP(y) + (1 - LP)(gd)`` the same Tustin filter needs no integral: ``1 - LP`` has a zero at DC,
    ``(1 - LP)(gd) = 1/(1+c) * 1/(1 + a1 z^-1)`` applied to the increments ``Ts u_{k-N-1}``, so every
    state stays bounded (in float the growing integral would cost ~5e-3 deg after an hour).
    """
    c = 0.5 * beta_rad_s * dt_s
    b0 = c / (1.0 + c)
    a1 = -(1.0 - c) / (1.0 + c)
    consts = (Const("TL_CF_B0", b0, f"Tustin low-pass beta/(s+beta): b0 = c/(1+c), c = beta Ts/2, beta_rad_s = {beta_rad_s!r} {sources['beta_rad_s']}"),
              Const("TL_CF_A1", a1, "and a1 = -(1-c)/(1+c)"),
              Const("TL_CF_HP", 1.0 / (1.0 + c), "the complementary high-pass on the gyro increments: 1/(1+c)"))
    defines = (("TL_CF_N", N, f"gyro delay N, samples: delay_samples {sources['delay_samples']}"),)
    fields = (Field("real", "cf_z", (), 1, "low-pass state (tilt branch)"),
              Field("real", "cf_h", (), 1, "high-passed delayed gyro integral, deg"),
              Field("real", "cf_ubuf", ("TL_CF_N + 1",), N + 1, "last N + 1 gyro samples, deg/s (ring)"),
              Field("int", "cf_pos", (), 1, ""), Field("int", "cf_count", (), 1, "samples seen, up to N + 1"))
    step = r"""
    /* --- complementary filter, eq. 34-35 (ref_cf), as LP(tilt) + HP(delayed gyro integral) */
    {
        $T delta = 0.0, low;
        if (f->cf_count >= TL_CF_N + 1) delta = TL_DT_S * f->cf_ubuf[f->cf_pos];   /* Ts u_{k-N-1} */
        else f->cf_count += 1;
        f->cf_ubuf[f->cf_pos] = u;
        f->cf_pos = (f->cf_pos + 1) % (TL_CF_N + 1);
        if (first) { f->cf_z = (1.0 - TL_CF_B0) * y; f->cf_h = 0.0; }   /* low-pass in steady state on the first sample */
        low = TL_CF_B0 * y + f->cf_z;
        f->cf_z = TL_CF_B0 * y - TL_CF_A1 * low;
        f->cf_h = -TL_CF_A1 * f->cf_h + TL_CF_HP * delta;
        """ + ("out" if final else "y") + """ = low + f->cf_h;
    }
"""
    return Block("cf", fields, consts, step, defines=defines, ops=10, ops_note="complementary filter ~10")


def _mat(a) -> list:
    return [[float(v) for v in row] for row in np.atleast_2d(a)]


def horizon_block(F, G, Q, H, R, P0, x0_mask, NH: int, ma_L: int | None, dt_s: float, title: str,
                  sources: dict, every_sample: bool = False) -> Block:
    """The delayed-horizon Kalman filter (ref_horizon / ref_model; kf is NH = 0).

    The state lives at ``s = k - NH``: predicted with ``u_{s-1}``, corrected by a fresh tilt
    sample (which measures ``H x_s``), then the angle is predicted to ``k`` with the ``NH``
    gyro samples since. Requires the angle row ``F[0] = [1, F01, 0...]``, ``F[1] = e_1``,
    ``G[1] = 0`` (the lag states never feed the angle), checked here.
    """
    F, G, H, P0 = np.asarray(F, float), np.asarray(G, float), np.asarray(H, float), np.asarray(P0, float)
    D = F.shape[0]
    if not (F[0, 0] == 1.0 and np.all(F[0, 2:] == 0.0) and np.all(F[1] == np.eye(D)[1]) and G[1] == 0.0):
        raise ValueError("horizon_block: the angle row must be [1, F01, 0...] and the bias constant")
    qa, qb = float(Q[0, 0]), float(Q[1, 1])
    consts = [Const("TL_F", _mat(F), f"{title}: one-step transition of the state [theta, b, ...]"),
              Const("TL_G", [float(v) for v in G], "gyro input column"),
              Const("TL_H", [float(v) for v in H], "measurement row (what a fresh tilt sample measures)"),
              Const("TL_R", R, sources["R"]),
              Const("TL_QA", qa, sources["q_angle_deg2"]),
              Const("TL_QB", qb, sources["q_bias_dps2"]),
              Const("TL_P0", _mat(P0), sources["P0"]),
              Const("TL_X0", [float(v) for v in x0_mask], "initial state = this times the first tilt sample")]
    defines = [("TL_D", D, "state dimension"), ("TL_NH", NH, sources["NH"]), ("TL_UBUF", NH + 1, "gyro ring length")]
    fields = [Field("real", "hz_x", ("TL_D",), D, "state at the horizon k - NH"),
              Field("real", "hz_P", ("TL_D", "TL_D"), D * D, "its covariance"),
              Field("real", "hz_u", ("TL_UBUF",), NH + 1, "last NH + 1 gyro samples, deg/s (ring)"),
              Field("real", "hz_tilt0", (), 1, "first tilt sample, deg"),
              Field("int", "hz_head", (), 1, ""), Field("int", "hz_count", (), 1, "samples seen, up to NH + 1")]
    meas = "y"
    if ma_L is not None:
        defines.append(("TL_MA_L", ma_L, "the sensor's moving-average window, samples: round(window_s / Ts)"))
        consts.append(Const("TL_MA_SCALE", dt_s / ma_L, "Ts / L: the window's gyro-integral weight"))
        meas = "ym"
    ub = "f->hz_u[(f->hz_head - (%s) + TL_UBUF) %% TL_UBUF]"
    ma_code = ""
    if ma_L is not None:
        ma_code = r"""
                /* the window rewritten with the gyro: y - (Ts/L) sum_m (L-1-m) u_{s+m} */
                $T wsum = 0.0;
                j = f->hz_head - TL_NH;               /* u_s: NH samples back */
                if (j < 0) j += TL_UBUF;
                for (i = 0; i <= TL_MA_L - 2; ++i) {
                    wsum += ($T)(TL_MA_L - 1 - i) * f->hz_u[j];
                    if (++j == TL_UBUF) j = 0;
                }
                ym = y - TL_MA_SCALE * wsum;
"""
    step = r"""
    /* --- """ + title + r""" */
    {
        int i, j, l;
        $T th;
        if (first) f->hz_tilt0 = y;
        if (f->hz_count < TL_NH) {           /* nothing of the log's span has arrived yet */
            th = f->hz_tilt0;
            for (i = 0; i < f->hz_count; ++i) th += TL_G[0] * f->hz_u[i];   /* the ring has not wrapped yet */
            out = th;
        } else {
            if (f->hz_count == TL_NH) {       /* the horizon reaches the first sample */
                for (i = 0; i < TL_D; ++i) {
                    f->hz_x[i] = TL_X0[i] * f->hz_tilt0;
                    for (j = 0; j < TL_D; ++j) f->hz_P[i][j] = TL_P0[i][j];
                }
            } else {                          /* predict the horizon with u_{s-1} */
                $T us = """ + ub % "TL_NH + 1" + r""", xn[TL_D], FP[TL_D][TL_D];
                for (i = 0; i < TL_D; ++i) {
                    xn[i] = TL_G[i] * us;
                    for (j = 0; j < TL_D; ++j) xn[i] += TL_F[i][j] * f->hz_x[j];
                }
                for (i = 0; i < TL_D; ++i)
                    for (j = 0; j < TL_D; ++j) {
                        FP[i][j] = 0.0;
                        for (l = 0; l < TL_D; ++l) FP[i][j] += TL_F[i][l] * f->hz_P[l][j];
                    }
                for (i = 0; i < TL_D; ++i) {
                    f->hz_x[i] = xn[i];
                    for (j = 0; j < TL_D; ++j) {
                        $T v = 0.0;
                        for (l = 0; l < TL_D; ++l) v += FP[i][l] * TL_F[j][l];
                        f->hz_P[i][j] = v;
                    }
                }
                f->hz_P[0][0] += TL_QA;
                f->hz_P[1][1] += TL_QB;
            }
            if (""" + ("1" if every_sample else "tilt_new") + r""") {                   /* a fresh tilt sample measures H x at the horizon */
                $T PH[TL_D], S = TL_R, e, K[TL_D];""" + ("\n                $T ym;" if ma_L is not None else "") + ma_code + r"""
                e = """ + meas + r""";
                for (i = 0; i < TL_D; ++i) {
                    PH[i] = 0.0;
                    for (j = 0; j < TL_D; ++j) PH[i] += f->hz_P[i][j] * TL_H[j];
                    e -= TL_H[i] * f->hz_x[i];
                }
                for (i = 0; i < TL_D; ++i) S += TL_H[i] * PH[i];
                for (i = 0; i < TL_D; ++i) { K[i] = PH[i] / S; f->hz_x[i] += K[i] * e; }
                for (i = 0; i < TL_D; ++i)
                    for (j = 0; j < TL_D; ++j) f->hz_P[i][j] -= K[i] * K[j] * S;
            }
            th = f->hz_x[0];                  /* predict the angle from the horizon to now: u_s .. u_{k-1} */
            j = f->hz_head - TL_NH;
            if (j < 0) j += TL_UBUF;
            for (i = 0; i < TL_NH; ++i) {
                th += TL_F[0][1] * f->hz_x[1] + TL_G[0] * f->hz_u[j];
                if (++j == TL_UBUF) j = 0;
            }
            out = th;
        }
        f->hz_u[f->hz_head] = u;
        f->hz_head = (f->hz_head + 1) % TL_UBUF;
        if (f->hz_count <= TL_NH) f->hz_count += 1;
    }
"""
    ops = (2 * D * D + 2 * D) + (4 * D ** 3 + 2) + (6 * D * D + 7 * D + 2) + 4 * NH
    if ma_L is not None:
        ops += 3 * (ma_L - 1) + 2
    return Block("horizon", tuple(fields), tuple(consts), step, defines=tuple(defines), ops=ops,
                 ops_note=f"{D}-state covariance recursion ~{(2 * D * D + 2 * D) + (4 * D ** 3 + 2) + (6 * D * D + 7 * D + 2)}, "
                          f"the angle predicted over {NH} samples ~{4 * NH}"
                          + (f", the window's gyro sum ~{3 * (ma_L - 1) + 2}" if ma_L is not None else ""))


def mkf_block(F, Q, A1: float, A2: float, P0, N: int, sources: dict) -> Block:
    """The paper's modified KF, eq. 30-33 (ref_mkf, N > 0), with O(1) memory.

    Only the estimate and covariance held at the last update instant are kept, and eq. 32's product
    ``M = prod F (I - K H)`` is accumulated as the samples between instants pass.
    """
    F = np.asarray(F, float)
    consts = [Const("TL_F", _mat(F), "one-step transition of [theta, b] (eq. 24)"),
              Const("TL_G0", F[0, 1] * -1.0, "gyro input: Ts"),
              Const("TL_A1", A1, sources["A1_deg2"]),
              Const("TL_QA", float(Q[0, 0]), sources["q_angle_deg2"]),
              Const("TL_QB", float(Q[1, 1]), sources["q_bias_dps2"]),
              Const("TL_P0", _mat(P0), sources["P0"])]
    finite_a2 = bool(np.isfinite(A2))
    if finite_a2:
        consts.append(Const("TL_A2", A2, sources["A2_deg2"]))
    defines = (("TL_MKF_N", N, sources["N"]),)
    fields = (Field("real", "mk_x", ("2",), 2, "estimate [theta, b]"), Field("real", "mk_P", ("2", "2"), 4, "covariance"),
              Field("real", "mk_xd", ("2",), 2, "estimate held at the last update instant"),
              Field("real", "mk_Pd", ("2", "2"), 4, "covariance held there"),
              Field("real", "mk_M", ("2", "2"), 4, "eq. 32's product since then"),
              Field("real", "mk_uprev", (), 1, "previous gyro sample, deg/s"),
              Field("int", "mk_phase", (), 1, "k mod N"))
    a2 = ""
    if finite_a2:
        a2 = r"""
        else {                                    /* between instants: a normal update with variance A2 */
            S = f->mk_P[0][0] + TL_A2;
            e = y - f->mk_x[0];
            for (i = 0; i < 2; ++i) { K[i] = f->mk_P[i][0] / S; f->mk_x[i] += K[i] * e; }
            for (i = 0; i < 2; ++i) for (j = 0; j < 2; ++j) f->mk_P[i][j] -= K[i] * K[j] * S;
        }"""
    step = r"""
    /* --- modified Kalman filter, eq. 30-33 (ref_mkf) */
    {
        int i, j, l;
        $T K[2] = {0.0, 0.0}, S, e;
        if (first) {
            f->mk_x[0] = y; f->mk_x[1] = 0.0;
            for (i = 0; i < 2; ++i) for (j = 0; j < 2; ++j) f->mk_P[i][j] = TL_P0[i][j];
        } else {
            $T xn0 = TL_F[0][0] * f->mk_x[0] + TL_F[0][1] * f->mk_x[1] + TL_G0 * f->mk_uprev, FP[2][2];
            f->mk_x[1] = TL_F[1][0] * f->mk_x[0] + TL_F[1][1] * f->mk_x[1];
            f->mk_x[0] = xn0;
            for (i = 0; i < 2; ++i) for (j = 0; j < 2; ++j) {
                FP[i][j] = 0.0;
                for (l = 0; l < 2; ++l) FP[i][j] += TL_F[i][l] * f->mk_P[l][j];
            }
            for (i = 0; i < 2; ++i) for (j = 0; j < 2; ++j) {
                f->mk_P[i][j] = 0.0;
                for (l = 0; l < 2; ++l) f->mk_P[i][j] += FP[i][l] * TL_F[j][l];
            }
            f->mk_P[0][0] += TL_QA;
            f->mk_P[1][1] += TL_QB;
        }
        if (f->mk_phase == 0 && !first) {         /* update instant: y_k measures theta_{k-N} */
            $T Kd[2], FK[2], MFK[2];
            S = f->mk_Pd[0][0] + TL_A1;
            for (i = 0; i < 2; ++i) Kd[i] = f->mk_Pd[i][0] / S;
            for (i = 0; i < 2; ++i) FK[i] = TL_F[i][0] * Kd[0] + TL_F[i][1] * Kd[1];
            for (i = 0; i < 2; ++i) MFK[i] = f->mk_M[i][0] * FK[0] + f->mk_M[i][1] * FK[1];
            e = y - f->mk_xd[0];
            for (i = 0; i < 2; ++i) f->mk_x[i] += MFK[i] * e;
            for (i = 0; i < 2; ++i) for (j = 0; j < 2; ++j) f->mk_P[i][j] -= MFK[i] * MFK[j] * S;
        }""" + a2 + r"""
        if (f->mk_phase == 0) {                   /* hold this instant's estimate; restart eq. 32's product */
            for (i = 0; i < 2; ++i) {
                f->mk_xd[i] = f->mk_x[i];
                for (j = 0; j < 2; ++j) { f->mk_Pd[i][j] = f->mk_P[i][j]; f->mk_M[i][j] = i == j ? 1.0 : 0.0; }
            }
        } else {                                  /* M <- F (I - K H) M */
            $T A[2][2], Mn[2][2];
            for (i = 0; i < 2; ++i) {
                A[i][0] = TL_F[i][0] * (1.0 - K[0]) - TL_F[i][1] * K[1];
                A[i][1] = TL_F[i][1];
            }
            for (i = 0; i < 2; ++i) for (j = 0; j < 2; ++j) Mn[i][j] = A[i][0] * f->mk_M[0][j] + A[i][1] * f->mk_M[1][j];
            for (i = 0; i < 2; ++i) for (j = 0; j < 2; ++j) f->mk_M[i][j] = Mn[i][j];
        }
        out = f->mk_x[0];
        f->mk_phase = (f->mk_phase + 1) % TL_MKF_N;
        f->mk_uprev = u;
    }
"""
    return Block("mkf", fields, tuple(consts), step, defines=defines, ops=120,
                 ops_note="2-state covariance recursion, eq. 31's correction and eq. 32's product ~120")
