"""C blocks for the input corrections, from :mod:`tiltlog.filters.reference_inputs`.

In the step function they run in ``run_method``'s order: the clipped peaks rebuilt (``rate`` and the
integral correction ``corr``), the gyro's lag undone (``rate``), then ``u = rate + corr`` drives the
filter, both divided by the gyro's scale when it is not 1; for ``model`` the dynamic acceleration is
taken out of the tilt ``y`` with ``rate``.
"""

from __future__ import annotations

import math

from scipy import signal

from tiltlog.export.cgen import Block, Const, Field
from tiltlog.filters.inputs import CLIP_SLOPE_WINDOW_S, _OMEGA_MIN_STRETCH
from tiltlog.timebase import to_samples, to_samples_dt

__all__ = ["clip_block", "gyro_lag_block", "gyro_scale_block", "dynamic_acceleration_block"]

_CLIP_HELPERS = r"""
static $T tl_clampr($T v, $T lo, $T hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* Time between a sample `below` under the rail and the rail, at `slope` (within one sample). */
static $T tl_crossing($T below, $T slope)
{
    if (slope > 0.0) { $T t = below / slope; return t < TL_DT_S ? t : TL_DT_S; }
    return 0.5 * TL_DT_S;
}

/* The cubic over the rail on 0..d (Hermite, slopes s1 in and -s2 out), clipped at 0. */
static $T tl_cap($T tau, $T s1, $T s2, $T d)
{
    $T x, v;
    if (!(d > 0.0) || (s1 <= 0.0 && s2 <= 0.0)) return 0.0;
    x = tl_clampr(tau / d, 0.0, 1.0);
    v = d * (s1 * (x * x * x - 2.0 * x * x + x) - s2 * (x * x * x - x * x));
    return v > 0.0 ? v : 0.0;
}

/* While on the rail: the oscillation rail cos(w tau) + (s1 / w) sin(w tau) above the rail. */
static $T tl_harmonic($T tau, $T s1, $T w)
{
    $T wt, v;
    if (!(s1 > 0.0 && w > 0.0)) return 0.0;
    wt = tl_clampr(w * tau, 0.0, 2.0 * atan2(s1, TL_RAIL_DPS * w));
    v = TL_RAIL_DPS * cos(wt) + s1 / w * sin(wt) - TL_RAIL_DPS;
    return v > 0.0 ? v : 0.0;
}

/* Angular frequency of an oscillation d above the rail crossing it at `slope`:
 * cot(w d / 2) = rail w / slope on (0, pi / d), by bisection; -1 when there is none. */
static $T tl_omega_of($T slope, $T d)
{
    $T lo, hi, mid;
    int i;
    if (!(slope > 0.0 && d > 0.0)) return -1.0;
    lo = 1e-9 * TL_PI / d;
    hi = (1.0 - 1e-9) * TL_PI / d;
    for (i = 0; i < TL_BISECT; ++i) {
        mid = 0.5 * (lo + hi);
        if (1.0 / tan(mid * d / 2.0) - TL_RAIL_DPS * mid / slope > 0.0) lo = mid; else hi = mid;
    }
    return 0.5 * (lo + hi);
}
"""

_CLIP_STEP = r"""
    /* --- clipped-gyro rebuild (tiltlog.filters.reference_inputs.ref_rebuild_clipped_parts) */
    {
        int si, j;
        $T gk = gyro_dps;
        rate = gk;
        for (si = 0; si < 2; ++si) {            /* first: stretches waiting for their exit slope */
            $T sg = si ? -1.0 : 1.0, s1 = f->clip_s1[si], s2 = 0.0, d, sum, w;
            int known = 0;
            if (!f->clip_wait[si]) continue;
            f->clip_since[si] += 1;
            if (sg * gk >= TL_LEVEL_DPS) { s2 = s1; known = 1; }
            else if (f->clip_since[si] == TL_CLIP_M) {
                s2 = (f->clip_xb[si] - sg * gk) / (($T)TL_CLIP_M * TL_DT_S);
                if (s2 < 0.0) s2 = 0.0;
                known = 1;
            }
            if (!known) continue;
            d = ($T)(f->clip_len[si] + 1) * TL_DT_S - f->clip_tin[si] - tl_crossing(TL_RAIL_DPS - f->clip_xb[si], s2);
            sum = 0.0;
            for (j = 0; j < f->clip_len[si]; ++j) sum += tl_cap(($T)(j + 1) * TL_DT_S - f->clip_tin[si], s1, s2, d);
            corr += sg * (sum - f->clip_used[si]);
            w = tl_omega_of(0.5 * (s1 + s2), d);
            if (w > 0.0 && d >= ($T)(TL_MIN_STRETCH * TL_CLIP_M) * TL_DT_S) f->clip_omega = w;
            f->clip_wait[si] = 0;
        }
        for (si = 0; si < 2; ++si) {            /* then: the rails */
            $T sg = si ? -1.0 : 1.0;
            if (sg * gk >= TL_LEVEL_DPS) {
                if (!f->clip_on[si]) {
                    f->clip_on[si] = 1;
                    f->clip_len[si] = 0;
                    f->clip_used[si] = 0.0;
                    f->clip_skip[si] = first;
                    if (!first) {
                        int ok = f->clip_seen >= TL_CLIP_M + 1;
                        /* hist[k-1-m .. k-1]: ring positions clip_pos .. clip_pos + m */
                        for (j = 0; ok && j <= TL_CLIP_M; ++j)
                            ok = sg * f->clip_hist[(f->clip_pos + j) % (TL_CLIP_M + 1)] < TL_LEVEL_DPS;
                        f->clip_s1[si] = 0.0;
                        if (ok) {
                            $T s = (sg * f->clip_hist[(f->clip_pos + TL_CLIP_M) % (TL_CLIP_M + 1)]
                                     - sg * f->clip_hist[f->clip_pos]) / (($T)TL_CLIP_M * TL_DT_S);
                            f->clip_s1[si] = s > 0.0 ? s : 0.0;
                        }
                        f->clip_tin[si] = tl_crossing(TL_RAIL_DPS - sg * f->clip_hist[(f->clip_pos + TL_CLIP_M) % (TL_CLIP_M + 1)],
                                                      f->clip_s1[si]);
                        f->clip_om[si] = f->clip_omega;
                    }
                }
                f->clip_len[si] += 1;
                if (!f->clip_skip[si]) {
                    $T uh = tl_harmonic(($T)f->clip_len[si] * TL_DT_S - f->clip_tin[si], f->clip_s1[si], f->clip_om[si]);
                    f->clip_used[si] += uh;
                    rate = sg * (TL_RAIL_DPS + uh);
                }
            } else if (f->clip_on[si]) {
                f->clip_on[si] = 0;
                if (!f->clip_skip[si]) { f->clip_wait[si] = 1; f->clip_since[si] = 0; f->clip_xb[si] = sg * gk; }
            }
        }
        /* keep the last m + 1 raw samples; clip_pos is the oldest */
        f->clip_hist[f->clip_pos] = gk;
        f->clip_pos = (f->clip_pos + 1) % (TL_CLIP_M + 1);
        if (f->clip_seen < TL_CLIP_M + 1) f->clip_seen += 1;
    }
"""


def clip_block(range_dps: float, dt_s: float, source: str, single: bool) -> Block | None:
    """The clipped-peak rebuild (None when ``range_dps`` is inf)."""
    if not math.isfinite(range_dps):
        return None
    m = max(2, to_samples_dt(CLIP_SLOPE_WINDOW_S, dt_s))
    consts = (
        Const("TL_RAIL_DPS", range_dps, f"gyro rail (clipping level), deg/s: gyro_range_dps, {source}"),
        Const("TL_LEVEL_DPS", range_dps * (1 - 1e-9), "a sample at or above this is on the rail: rail * (1 - 1e-9)"),
        Const("TL_PI", math.pi, "pi"),
    )
    defines = (("TL_CLIP_M", m, f"slope secant span, samples: round({CLIP_SLOPE_WINDOW_S} s / Ts), at least 2"),
               ("TL_MIN_STRETCH", _OMEGA_MIN_STRETCH, "a stretch tells the motion's frequency if >= this many spans"),
               ("TL_BISECT", 40 if single else 64, "bisection steps for the frequency (to the type's resolution)"))
    fields = (
        Field("real", "clip_hist", ("TL_CLIP_M + 1",), m + 1, "last m + 1 raw gyro samples, deg/s (ring)"),
        Field("real", "clip_s1", ("2",), 2, "per sign: slope on reaching the rail, deg/s^2"),
        Field("real", "clip_tin", ("2",), 2, "per sign: time from the crossing to the first sample on the rail, s"),
        Field("real", "clip_om", ("2",), 2, "per sign: frequency the stretch is extrapolated with, rad/s"),
        Field("real", "clip_used", ("2",), 2, "per sign: sum of the extrapolation used so far, deg/s"),
        Field("real", "clip_xb", ("2",), 2, "per sign: first sample off the rail (signed), deg/s"),
        Field("real", "clip_omega", (), 1, "the motion's frequency from the last finished stretch, rad/s (-1: none)"),
        Field("int", "clip_on", ("2",), 2, ""), Field("int", "clip_skip", ("2",), 2, ""),
        Field("int", "clip_wait", ("2",), 2, ""), Field("int", "clip_len", ("2",), 2, "samples on the rail"),
        Field("int", "clip_since", ("2",), 2, "samples since leaving the rail"),
        Field("int", "clip_pos", (), 1, ""), Field("int", "clip_seen", (), 1, ""),
    )
    init = "    f->clip_omega = -1.0;\n"
    ops = 2 * 12 + 2 * (m + 1) + 30
    return Block("clip", fields, consts, _CLIP_STEP, init, _CLIP_HELPERS, defines, ops=ops,
                 ops_note=(f"clipped-gyro rebuild ~{ops} (worst step: where a stretch's exit slope becomes known, "
                           f"also ~20 per sample it spent on the rail and {40 if single else 64} bisection steps)"),
                 math=True)


def gyro_lag_block(lag_s: float, dt_s: float, source: str) -> Block | None:
    """``rate_k + (lag / Ts) (rate_k - rate_{k-1})`` (None when ``lag_s`` is 0)."""
    if not lag_s > 0:
        return None
    step = r"""
    /* --- gyro-lag compensation (ref_compensate_gyro_lag) */
    {
        $T r = rate;
        if (!first) rate = r + TL_GYRO_LAG_RATIO * (r - f->lag_prev);
        f->lag_prev = r;
    }
"""
    return Block("gyro_lag", (Field("real", "lag_prev", (), 1, "previous rebuilt rate, deg/s"),),
                 (Const("TL_GYRO_LAG_RATIO", lag_s / dt_s, f"gyro_lag_s / Ts = {lag_s!r} s / Ts; gyro_lag_s {source}"),),
                 step, ops=3, ops_note="gyro-lag compensation ~3")


def gyro_scale_block(scale: float, source: str) -> Block | None:
    """``u = (rate + corr) / scale`` and ``rate / scale`` as :func:`ref_method` (None when ``scale`` is 1).

    Runs after ``u = rate + corr``: the rebuilt, lag-compensated rate and the integral corrections
    are both divided, and so is the rate the dynamic acceleration differentiates.
    """
    if scale == 1.0:
        return None
    step = r"""
    /* --- gyro scale divided out (ref_method: the reading is gyro_scale x rate) */
    u = u / TL_GYRO_SCALE;
    rate = rate / TL_GYRO_SCALE;
"""
    return Block("gyro_scale", (), (Const("TL_GYRO_SCALE", scale, f"the gyro reads this times the rate: gyro_scale, {source}"),),
                 step, ops=2, ops_note="gyro scale ~2")


def dynamic_acceleration_block(sensor, dt_s: float) -> Block | None:
    """``y -= accel_s2 * (lag * delay)(rate')`` as :func:`ref_remove_dynamic_acceleration` (None without the term)."""
    if sensor is None or not sensor.accel_s2 > 0:
        return None
    fs = 1.0 / dt_s
    nd = to_samples(sensor.delay_s, fs)
    consts = [Const("TL_ACCEL_S2", sensor.accel_s2, "dynamic-acceleration term r/g, s^2: [identified.model] accel_s2")]
    fields = [Field("real", "acc_prev", (), 1, "previous compensated rate, deg/s")]
    defines = []
    lines = ["    /* --- dynamic acceleration out of the tilt (ref_remove_dynamic_acceleration) */", "    {",
             "        $T acc = first ? 0.0 : (rate - f->acc_prev) / TL_DT_S, lagged;", "        f->acc_prev = rate;"]
    ops = 3
    if sensor.kind in ("first_order", "second_order"):
        if sensor.kind == "first_order":
            b, a = signal.bilinear([1.0], [sensor.tau_s, 1.0], fs)
        else:
            w0 = 2 * math.pi * sensor.f0_hz
            b, a = signal.bilinear([w0 * w0], [1.0, 2 * sensor.zeta * w0, w0 * w0], fs)
        b, a = [float(v) for v in b], [float(v) for v in a]
        consts += [Const("TL_ACC_B", b, f"bilinear transform of the {sensor.kind} lag: numerator"),
                   Const("TL_ACC_A", a, "and denominator (a[0] = 1)")]
        order = len(a) - 1
        fields.append(Field("real", "acc_z", (str(order),), order, "lag filter state (transposed direct form II)"))
        lines.append("        lagged = TL_ACC_B[0] * acc + f->acc_z[0];")
        for i in range(order):
            nxt = f" + f->acc_z[{i + 1}]" if i + 1 < order else ""
            lines.append(f"        f->acc_z[{i}] = TL_ACC_B[{i + 1}] * acc - TL_ACC_A[{i + 1}] * lagged{nxt};")
        ops += 2 + 4 * order
    elif sensor.kind == "moving_average":
        L = max(1, to_samples(sensor.window_s, fs))
        defines.append(("TL_ACC_L", L, "the lag's moving-average window, samples: round(window_s / Ts)"))
        fields += [Field("real", "acc_win", ("TL_ACC_L",), L, "last L accelerations (ring)"),
                   Field("int", "acc_wpos", (), 1, "")]
        lines += ["        { int j; $T s = 0.0;",
                  "          f->acc_win[f->acc_wpos] = acc; f->acc_wpos = (f->acc_wpos + 1) % TL_ACC_L;",
                  "          for (j = 0; j < TL_ACC_L; ++j) s += f->acc_win[j];",
                  "          lagged = s / ($T)TL_ACC_L; }"]
        ops += L + 1
    else:
        lines.append("        lagged = acc;")
    if nd > 0:
        defines.append(("TL_ACC_ND", nd, "the sensor's pure delay, samples: round(delay_s / Ts)"))
        fields += [Field("real", "acc_delay", ("TL_ACC_ND",), nd, "lagged accelerations waiting out the delay (ring)"),
                   Field("int", "acc_dpos", (), 1, "")]
        lines += ["        { $T held = f->acc_delay[f->acc_dpos];",
                  "          f->acc_delay[f->acc_dpos] = lagged; f->acc_dpos = (f->acc_dpos + 1) % TL_ACC_ND;",
                  "          lagged = held; }"]
    lines += ["        y = y - TL_ACCEL_S2 * lagged;", "    }", ""]
    return Block("dynamic_acceleration", tuple(fields), tuple(consts), "\n".join(lines) + "\n", defines=tuple(defines),
                 ops=ops + 2, ops_note=f"dynamic-acceleration removal ~{ops + 2}")
