"""The independent rig of the held-out study (studies/indep_rig.py): its physics, checked by hand."""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import signal

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "studies"))
import indep_rig as ir  # noqa: E402

from tiltlog.io import load_log  # noqa: E402

G = ir.G_M_S2


def _static(rig, theta_deg, duration_s=6.0):
    t = np.arange(-4.0, duration_s + 1.0, 1.0 / rig.sim_rate_hz)
    return ir.Motion(t, np.full(t.size, math.radians(theta_deg)), np.zeros(t.size), np.zeros(t.size))


def test_static_tilt_reads_the_angle_through_the_whole_chain():
    rig = replace(ir.RIGS[0], accel_noise_m_s2=0.0)
    for theta in (-50.0, 0.0, 12.34, 75.0):
        m = _static(rig, theta)
        t_log = np.arange(0.0, 5.0, 1.0 / rig.log_rate_hz)
        tilt = ir._tilt_channel(rig, m, t_log, np.random.default_rng(0))
        assert_allclose(tilt, round(theta / rig.quant_deg) * rig.quant_deg, atol=1e-9)


def test_centripetal_and_tangential_terms_are_the_textbook_ones():
    r = 0.3
    f_t, f_r = ir.specific_force(math.radians(30.0), 2.0, 0.0, r)  # turning at 2 rad/s through 30 deg
    assert_allclose([f_t, f_r], [G * 0.5, G * math.cos(math.radians(30.0)) + r * 4.0], rtol=1e-12)
    assert_allclose(ir.pitch_deg(f_t, f_r), math.degrees(math.atan2(G * 0.5, G * math.cos(math.radians(30)) + 1.2)))
    # the centripetal term makes the sensor read *less* than the angle; at the bottom it reads 0 whatever the rate
    assert ir.pitch_deg(f_t, f_r) < 30.0
    assert_allclose(ir.pitch_deg(*ir.specific_force(0.0, 5.0, 0.0, r)), 0.0, atol=1e-12)
    # tangential: theta'' = 1 rad/s^2 at the bottom reads atan(r/g)
    assert_allclose(ir.pitch_deg(*ir.specific_force(0.0, 0.0, 1.0, r)), math.degrees(math.atan(r / G)), rtol=1e-12)


def test_pitch_is_limited_to_90_deg():
    th = np.radians(np.linspace(-179, 179, 359))
    p = ir.pitch_deg(*ir.specific_force(th, 0.0, 0.0, 0.1))
    assert np.all(np.abs(p) <= 90.0)
    assert_allclose(ir.pitch_deg(*ir.specific_force(math.radians(120.0), 0.0, 0.0, 0.1)), 60.0, atol=1e-9)


@pytest.mark.parametrize("rig", ir.RIGS, ids=lambda r: r.name.split()[0])
def test_internal_filter_has_unit_dc_gain_and_the_stated_cutoff(rig):
    b, a = ir.internal_filter(rig)
    assert_allclose(np.sum(b) / np.sum(a), 1.0, rtol=1e-12)
    ts = ir.true_sensor(rig)
    _, h = signal.freqz(b, a, worN=[ts.bandwidth_hz], fs=ir._actual_rate_hz(rig))
    assert_allclose(abs(h[0]), 1 / math.sqrt(2), rtol=1e-4)
    if rig.filter_kind != "fir":
        assert_allclose(ts.bandwidth_hz, rig.cutoff_hz, rtol=0.01)  # the oscillator is 0.2 % off
    assert ts.group_delay_s > ts.pure_delay_s > rig.buffer_samples / rig.internal_rate_hz


def test_moving_average_truth_matches_the_closed_form():
    rig = ir.RIGS[0]  # 45 taps at 75 Hz, 15-sample FIFO, output every internal sample
    ts = ir.true_sensor(rig)
    fs = 75.0 * (1 + rig.clock_ppm * 1e-6)
    assert_allclose(ts.pure_delay_s, 15 / fs + 0.5 / 75, rtol=1e-12)
    assert_allclose(ts.group_delay_s - ts.pure_delay_s, 22 / fs, rtol=1e-6)
    assert_allclose(ts.bandwidth_hz, 0.443 * 75 / 45, rtol=0.01)


def test_gyro_reads_scaled_rate_plus_bias():
    rig = replace(ir.RIGS[1], gyro_noise_dps_rt_hz=0.0, gyro_bias_walk_dps_rt_s=0.0)
    t = np.arange(-4.0, 11.0, 1.0 / rig.sim_rate_hz)
    w = math.radians(20.0)
    m = ir.Motion(t, w * t, np.full(t.size, w), np.zeros(t.size))
    g = ir._gyro_channel(rig, m, np.arange(1.0, 10.0, 0.01), np.random.default_rng(0))
    assert_allclose(g.mean(), rig.gyro_scale * 20.0 + rig.gyro_bias_dps, atol=rig.gyro_lsb_dps)


def test_log_goes_through_the_real_reader(tmp_path):
    rig = ir.RIGS[0]
    rec = ir.record(rig, "mixed", 8.0, seed=3)
    path = tmp_path / "r.csv"
    ir.write_csv(path, rec)
    log = load_log(path)
    assert_allclose(log.sample_rate_hz, rig.log_rate_hz, rtol=1e-6)
    assert_allclose(log.encoder_deg, rec["encoder"], atol=1e-4)
    assert_allclose(log.gyro_dps, rec["gyro"], atol=1e-4)
    assert np.ptp(rec["truth"]) > 5.0 and np.all(np.abs(rec["tilt"]) <= 90.0)


@pytest.mark.parametrize("rig", [ir.RIGS[0], ir.RIGS[2], ir.RIGS[3]], ids=lambda r: r.name.split()[0])
def test_simulated_chain_has_the_true_response(rig):
    # a small slow sine through the whole tilt chain (no noise, no lever arm, fine steps) against true_response
    rig = replace(rig, accel_noise_m_s2=0.0, lever_arm_m=0.0, quant_deg=1e-6)
    t = np.arange(-4.0, 41.0, 1.0 / rig.sim_rate_hz)
    t_log = np.arange(0.0, 40.0, 1.0 / rig.log_rate_hz)
    for f in (0.2, 0.7):
        th = np.radians(2.0) * np.sin(2 * np.pi * f * t)
        m = ir.Motion(t, th, np.gradient(th, t), np.zeros(t.size))
        y = ir._tilt_channel(rig, m, t_log, np.random.default_rng(1))
        keep = t_log > 8.0
        basis = np.column_stack([np.sin(2 * np.pi * f * t_log), np.cos(2 * np.pi * f * t_log)])[keep]
        c, *_ = np.linalg.lstsq(basis, y[keep], rcond=None)
        measured = complex(c[0], c[1]) / 2.0  # sin -> 1, cos -> j
        expected = ir.true_response(rig, f)[0]
        assert_allclose(abs(measured), abs(expected), rtol=0.01)
        # phase within a quarter of the logger's sample at this frequency
        assert abs(np.angle(measured / expected)) < 2 * np.pi * f * 0.25 / rig.log_rate_hz + 2e-3
