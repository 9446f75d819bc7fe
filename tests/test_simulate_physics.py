"""The rig simulator's physics: delay and lag of the tilt sensor, lever arm, gyro, pendulum dynamics.

Oracles are written here independently of the simulator: a continuous-time model of the
sensor computed with scipy.signal.lsim / a cumulative-sum boxcar, the small-angle pendulum
period 2 pi sqrt(L/g) and its large-amplitude series, the 1/sqrt(2) of a first-order low-pass.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import signal

from tiltlog.simulate import RigConfig, simulate
from tiltlog.simulate.config import STANDARD_GRAVITY_M_S2
from tiltlog.simulate.profiles import Motion
from tiltlog.simulate.sensors import accelerometer_tilt_deg, gyro, tilt_sensor

CLEAN_TILT = dict(lever_arm_m=0.0, tilt_noise_deg=0.0, tilt_resolution_deg=0.0)


def rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


def best_shift_s(t_s, values, motion, shifts_s):
    """Shift tau minimising RMS(values(t) - theta(t - tau)) (a brute-force cross-correlation)."""
    errors = [rms(values - np.interp(t_s - tau, motion.t_s, motion.theta_deg)) for tau in shifts_s]
    return float(shifts_s[int(np.argmin(errors))])


def model_prediction(model, motion):
    """The continuous lag-plus-delay model applied to the true angle, as a function of time."""
    t, th = motion.t_s, motion.theta_deg
    if model.kind == "moving_average":
        n = int(round(model.window_s / (t[1] - t[0])))
        c = np.concatenate([[0.0], np.cumsum(th)])
        i = np.arange(th.size)
        lo = np.maximum(i - n + 1, 0)
        y = (c[i + 1] - c[lo]) / (i + 1 - lo)
    elif model.kind == "first_order":
        y = signal.lsim(([1.0], [model.tau_s, 1.0]), th, t - t[0], X0=[th[0] * model.tau_s])[1]
    elif model.kind == "second_order":
        w = 2 * np.pi * model.f0_hz
        ss = signal.StateSpace(*signal.tf2ss([w * w], [1.0, 2 * model.zeta * w, w * w]))
        x0 = np.linalg.solve(ss.A, -ss.B[:, 0] * th[0])
        y = signal.lsim(ss, th, t - t[0], X0=x0)[1]
    else:
        y = th
    return lambda tq: np.interp(tq - model.delay_s, t, y)


# ---------------------------------------------------------------- tilt sensor: delay and lag
@pytest.mark.parametrize("delay_s", [0.1, 0.35])
def test_tilt_lags_truth_by_the_configured_delay(delay_s):
    """No filter: the held output trails the truth by the delay plus half an update (the hold)."""
    cfg = RigConfig(profile="fast", duration_s=20.0, tilt_filter="none", tilt_delay_s=delay_s, **CLEAN_TILT)
    rec = simulate(cfg)
    tilt = rec.channels["tilt"]
    lag = best_shift_s(tilt.t_s, tilt.values, rec.motion, np.arange(0.0, 0.6, 0.0005))
    # the mean age of a held value is T/2 +- T/8 (100 Hz polls see 4 phases of the 75 Hz updates)
    assert lag == pytest.approx(delay_s + 0.5 / 75, abs=0.5 / 75 / 4 + 0.001)
    assert rec.sensor_model().group_delay_s == pytest.approx(delay_s + 0.5 / 75)


@pytest.mark.parametrize("kind", ["moving_average", "first_order", pytest.param("second_order", marks=pytest.mark.slow), "none"])
def test_sensor_model_is_what_the_simulated_sensor_does(kind):
    """Tilt minus model(truth) is only the hold's sawtooth; a model 10 ms off is clearly worse."""
    cfg = RigConfig(profile="one-direction", duration_s=30.0, tilt_filter=kind, tilt_bandwidth_hz=0.3, **CLEAN_TILT)
    rec = simulate(cfg)
    tilt = rec.channels["tilt"]
    model = rec.sensor_model()
    residual = rms(tilt.values - model_prediction(model, rec.motion)(tilt.t_s))
    vs_truth = rms(tilt.values - np.interp(tilt.t_s, rec.motion.t_s, rec.motion.theta_deg))
    for wrong in (-0.01, 0.01):
        off = model_prediction(replace(model, delay_s=model.delay_s + wrong), rec.motion)
        assert rms(tilt.values - off(tilt.t_s)) > 2 * residual
    assert residual < 0.03 * vs_truth
    assert residual < 0.06  # ~ peak rate 25 deg/s * T / sqrt(12)


def test_moving_average_step_response_is_a_ramp_over_the_window():
    """A quasi-static step seen through the 45-sample buffer: 45 equal steps over 44 updates."""
    cfg = RigConfig(duration_s=4.0, **CLEAN_TILT)
    t = np.arange(-2.0 * 2400, 4.1 * 2400 + 1) / 2400
    theta = np.where(t >= 1.0, 9.0, 0.0)
    step = Motion(t, theta, np.zeros_like(t), np.zeros_like(t))
    poll = np.arange(0.0, 4.0, 0.0005)
    out = tilt_sensor(cfg, step, poll, np.random.default_rng(0)).polled_deg
    levels = np.unique(out)
    assert levels.size == 46  # 0, 9/45, ..., 9
    assert_allclose(np.diff(levels), 9.0 / 45, atol=1e-9)
    first = poll[np.argmax(out > 0)]
    last = poll[np.argmax(out >= 9.0 - 1e-9)]
    assert last - first == pytest.approx(44 / 75, abs=0.001)
    assert 1.0 + 0.2 <= first <= 1.0 + 0.2 + 1 / 75 + 0.001  # first update after the step, plus the delay


# ---------------------------------------------------------------- dynamic acceleration
def test_static_accelerometer_reads_the_angle():
    t = np.linspace(0, 1, 11)
    theta = np.linspace(-80, 80, 11)
    still = Motion(t, theta, np.zeros_like(t), np.zeros_like(t))
    assert_allclose(accelerometer_tilt_deg(still, 0.3), theta, atol=1e-12)


def test_lever_arm_scales_a_pendulum_swing_by_one_minus_r_over_l():
    """For a free pendulum r theta'' = -(r/L) g sin(theta): the accelerometer reads ~ theta (1 - r/L)."""
    cfg = RigConfig(profile="swing", duration_s=10.0, amplitude_deg=5.0, pendulum_damping_per_s=0.0,
                    push_interval_s=0.0, pendulum_length_m=0.8)
    motion = simulate(cfg).motion
    swinging = motion.t_s >= 0  # held still at 5 deg before the release at t = 0
    theta = motion.theta_deg[swinging]
    for r in (0.0, 0.1, 0.4):
        raw = accelerometer_tilt_deg(motion, r)[swinging]
        gain = np.dot(raw, theta) / np.dot(theta, theta)
        assert gain == pytest.approx(1 - r / 0.8, abs=0.005)


def test_bigger_lever_arm_corrupts_tilt_more():
    errors = []
    for r in (0.0, 0.05, 0.2, 0.5):
        cfg = RigConfig(profile="fast", duration_s=15.0, tilt_filter="none", tilt_delay_s=0.0, lever_arm_m=r,
                        tilt_noise_deg=0.0, tilt_resolution_deg=0.0)
        rec = simulate(cfg)
        tilt = rec.channels["tilt"]
        errors.append(rms(tilt.values - np.interp(tilt.t_s - 0.5 / 75, rec.motion.t_s, rec.motion.theta_deg)))
    assert errors[0] < 0.3  # only the hold's sawtooth
    assert all(a < b for a, b in zip(errors, errors[1:]))
    assert errors[-1] > 5 * errors[0]


# ---------------------------------------------------------------- gyro
def test_fast_profile_saturates_the_gyro_briefly():
    rec = simulate(RigConfig(profile="fast", duration_s=30.0, seed=4))
    g = rec.channels["gyro"].values
    level = (922 * 5.0 / 1024 - 2.5) / 0.02667  # 75 deg/s rounded to the next ADC code: 75.06
    assert np.max(np.abs(g)) == pytest.approx(level)
    at_limit = np.abs(g) >= level - 1e-9
    assert 0.002 < at_limit.mean() < 0.05
    true_rate = np.interp(rec.channels["gyro"].t_s, rec.motion.t_s, rec.motion.omega_dps)
    assert np.all(np.abs(true_rate[at_limit]) > 70.0)  # 16 Hz lag and the 0.5 deg/s bias blur the edge
    assert g.max() > 0 > g.min() and np.any(g >= level - 1e-9) and np.any(g <= -level + 1e-9)


def test_slow_profiles_stay_inside_the_gyro_range():
    for profile in ("one-direction", "swing"):
        g = simulate(RigConfig(profile=profile, duration_s=60.0)).channels["gyro"].values
        assert np.max(np.abs(g)) < 72.0


@pytest.mark.parametrize("bias_dps", [0.0, 0.5, -1.2])
def test_gyro_bias_shows_as_drift_of_the_integral(bias_dps):
    cfg = RigConfig(profile="one-direction", duration_s=60.0, gyro_bias_dps=bias_dps, gyro_bias_rw_dps_per_sqrt_s=0.0)
    rec = simulate(cfg)
    gy, truth = rec.channels["gyro"], rec.channels["truth"]
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (gy.values[1:] + gy.values[:-1]) * np.diff(gy.t_s))])
    drift = integral - (truth.values - truth.values[0])
    slope = np.polyfit(gy.t_s, drift, 1)[0]
    assert slope == pytest.approx(bias_dps, abs=0.01)
    assert_allclose(rec.gyro_bias.values, bias_dps)


def test_gyro_bias_random_walk_has_the_configured_strength():
    cfg = RigConfig(duration_s=60.0, gyro_bias_dps=0.0, gyro_bias_rw_dps_per_sqrt_s=0.02)
    b = simulate(cfg).gyro_bias.values
    assert b[0] == pytest.approx(0.0, abs=0.002)
    assert np.std(np.diff(b)) == pytest.approx(0.02 * np.sqrt(0.01), rel=0.05)


def test_gyro_noise_and_16_hz_low_pass():
    cfg = RigConfig(gyro_bias_dps=0.0, gyro_bias_rw_dps_per_sqrt_s=0.0, gyro_adc_bits=20, gyro_noise_dps=0.0,
                    gyro_rate_hz=1000.0, sim_rate_hz=10000.0)
    t = np.arange(-1.0 * 10000, 3.0 * 10000 + 1) / 10000
    for f_hz, expected in ((1.0, 1 / np.sqrt(1 + (1 / 16) ** 2)), (16.0, 1 / np.sqrt(2))):
        omega = 20.0 * np.sin(2 * np.pi * f_hz * t)
        motion = Motion(t, np.zeros_like(t), omega, np.zeros_like(t))
        ts = np.arange(1.0, 3.0, 0.001)
        out, _ = gyro(cfg, motion, ts, np.random.default_rng(0))
        amplitude = np.sqrt(2) * rms(out)
        assert amplitude / 20.0 == pytest.approx(expected, rel=0.01)
    quiet = Motion(t, np.zeros_like(t), np.zeros_like(t), np.zeros_like(t))
    noisy, _ = gyro(replace(cfg, gyro_noise_dps=0.15), quiet, np.arange(0.0, 3.0, 0.001), np.random.default_rng(1))
    assert rms(noisy) == pytest.approx(0.15, rel=0.08)


# ---------------------------------------------------------------- pendulum
def zero_crossing_periods(t, x):
    i = np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]
    tc = t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])
    return np.diff(tc)


@pytest.mark.parametrize("length_m", [0.5, 1.0, 2.0])
def test_small_swing_period_is_two_pi_sqrt_l_over_g(length_m):
    cfg = RigConfig(profile="swing", duration_s=30.0, amplitude_deg=2.0, pendulum_length_m=length_m,
                    pendulum_damping_per_s=0.0, push_interval_s=0.0)
    truth = simulate(cfg).channels["truth"]
    periods = zero_crossing_periods(truth.t_s, truth.values)
    assert np.mean(periods) == pytest.approx(2 * np.pi * np.sqrt(length_m / STANDARD_GRAVITY_M_S2), rel=0.002)


def test_large_swing_is_slower_as_a_real_pendulum_is():
    """Period at 40 deg: T0 (1 + a^2/16 + 11 a^4/3072 + ...), 3 % longer -- not a fixed sine."""
    a = np.deg2rad(40.0)
    cfg = RigConfig(profile="swing", duration_s=30.0, amplitude_deg=40.0, pendulum_damping_per_s=0.0,
                    push_interval_s=0.0)
    truth = simulate(cfg).channels["truth"]
    t0 = 2 * np.pi * np.sqrt(1.0 / STANDARD_GRAVITY_M_S2)
    ratio = np.mean(zero_crossing_periods(truth.t_s, truth.values)) / t0
    assert ratio == pytest.approx(1 + a**2 / 16 + 11 * a**4 / 3072, abs=0.001)
    assert ratio > 1.03


def test_recorded_swing_obeys_the_pendulum_equation():
    """From the truth channel alone: theta'' = -(g/L) sin(theta) - c theta' away from pushes."""
    cfg = RigConfig(profile="swing", duration_s=60.0)
    rec = simulate(cfg)
    truth = rec.channels["truth"]
    h = 0.01
    th = np.deg2rad(truth.values)
    acc = (th[2:] - 2 * th[1:-1] + th[:-2]) / h**2
    vel = (th[2:] - th[:-2]) / (2 * h)
    model = -(STANDARD_GRAVITY_M_S2 / 1.0) * np.sin(th[1:-1]) - 0.1 * vel
    t = truth.t_s[1:-1]
    assert len(rec.motion.pushes_s) >= 3
    away = np.ones_like(t, dtype=bool)
    for p in rec.motion.pushes_s:
        away &= (t < p - 0.02) | (t > p + 0.22)
    assert np.max(np.abs(acc - model)[away]) < 0.002 * np.max(np.abs(acc))
    assert np.max(np.abs(acc - model)[~away]) > 0.1  # the pushes are there


def test_free_swing_decays_at_the_damping_rate():
    cfg = RigConfig(profile="swing", duration_s=30.0, amplitude_deg=10.0, pendulum_damping_per_s=0.2,
                    push_interval_s=0.0)
    truth = simulate(cfg).channels["truth"]
    x = truth.values
    peaks = np.nonzero((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:]))[0] + 1
    slope = np.polyfit(truth.t_s[peaks], np.log(x[peaks]), 1)[0]
    assert slope == pytest.approx(-0.1, rel=0.03)


def test_pushes_keep_the_swing_going():
    truth = simulate(RigConfig(profile="swing", duration_s=60.0, seed=7)).channels["truth"]
    for start in range(0, 60, 10):
        window = truth.values[(truth.t_s >= start) & (truth.t_s < start + 10)]
        assert 9.0 < np.max(np.abs(window)) <= 20.0 + 1e-9
