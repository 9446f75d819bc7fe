"""Clipped-gyro rebuild: its literal per-sample twin, causality, accuracy on known peaks, and its use."""

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from tiltlog.filters.reference_inputs import ref_rebuild_clipped
from tiltlog.errors import ParamsError
from tiltlog.filters import FilterParams, rebuild_clipped_gyro, run_method
from tiltlog.filters.inputs import CLIP_SLOPE_WINDOW_S
from tiltlog.log import Log
from tiltlog.paramset import Identified, ParamSet
from tiltlog.resolve import log_evidence, resolve_filter
from tiltlog.simulate import RigConfig, simulate
from tiltlog.sysid.model import SensorModel

def resolve_params(method, log, identified, paramset=None, flags=None):
    """The parameters the one resolution gives, the file as it is (identification fixed, no choice by the encoder)."""
    from dataclasses import replace

    ps = replace(paramset, identified=identified) if paramset is not None else ParamSet(identified=identified)
    return resolve_filter(method, log_evidence(log, ps, identify=False), ps, flags, choose=False).params



def clipped_swing(fs=100.0, amp_dps=60.0, rail=40.0, f_hz=0.5, seconds=20.0, noise=0.0, seed=0):
    t = np.arange(int(seconds * fs)) / fs
    rate = amp_dps * np.sin(2 * np.pi * f_hz * t + 0.3) * np.exp(-t / 60.0)
    rate = rate + np.random.default_rng(seed).normal(0, noise, t.size)
    return t, rate, np.clip(rate, -rail, rail)


@pytest.mark.parametrize("fs, rail, noise", [(100.0, 40.0, 0.0), (100.0, 30.0, 0.2), (1000.0, 45.0, 0.5), (200.0, 20.0, 0.1)])
def test_matches_its_literal_per_sample_twin(fs, rail, noise):
    _, _, g = clipped_swing(fs=fs, rail=rail, noise=noise, seconds=6.0 if fs > 500 else 20.0)
    m = max(2, int(round(CLIP_SLOPE_WINDOW_S * fs)))
    assert_allclose(rebuild_clipped_gyro(g, 1 / fs, rail), ref_rebuild_clipped(g, 1 / fs, rail, m), rtol=0, atol=1e-9)


def test_twin_edge_cases_a_rail_at_the_start_at_the_end_and_a_quick_return():
    g = np.array([40, 40, 39, 30, 20, 30, 36, 39, 40, 40, 40, 38, 40, 40, 35, 30, 25, 30, 35, 39, 40, 40.0])
    assert_allclose(rebuild_clipped_gyro(g, 0.01, 40.0), ref_rebuild_clipped(g, 0.01, 40.0, 3), atol=1e-9)
    # the quick return (one sample off the rail) carries the first stretch's correction
    out = rebuild_clipped_gyro(g, 0.01, 40.0)
    assert np.all(out[:2] == 40)                 # at the start: unknown entry, left on the rail
    assert np.all(out[-2:] >= 40)                # at the end: no exit, no correction
    assert np.sum(out[8:14]) > np.sum(g[8:14])


def test_causal_the_past_never_depends_on_the_future():
    _, _, g = clipped_swing(noise=0.2)
    out = rebuild_clipped_gyro(g, 0.01, 40.0)
    for k in (150, 333, 1001, 1500):
        h = g.copy()
        h[k:] = np.clip(h[k:] * 1.3 + 5.0, -40, 40)
        assert_allclose(rebuild_clipped_gyro(h, 0.01, 40.0)[:k], out[:k], rtol=0, atol=1e-12)


def test_rebuilds_the_clipped_angle():
    fs = 100.0
    t, rate, g = clipped_swing(fs=fs, noise=0.05)
    out = rebuild_clipped_gyro(g, 1 / fs, 40.0)
    truth = np.cumsum(rate) / fs
    raw_err = np.cumsum(g) / fs - truth
    rep_err = np.cumsum(out) / fs - truth
    # off the rail (and past the exit-slope secant) the whole peak is in: clipping lost up to ~7 deg
    # per half period, the rebuild leaves a few tenths
    m = int(round(CLIP_SLOPE_WINDOW_S * fs))
    on = np.abs(g) >= 40.0
    settled = ~np.convolve(on, np.ones(m + 1), mode="full")[:on.size].astype(bool)
    assert np.abs(raw_err[settled]).max() > 5.0
    assert np.abs(rep_err[settled]).max() < 0.1 * np.abs(raw_err[settled]).max()
    # on the rail the previous stretch's length extrapolates the peak: after the first stretch the
    # error there is a fraction of what holding the rail loses
    later = t > 2.0
    assert np.sqrt(np.mean(rep_err[on & later] ** 2)) < 0.25 * np.sqrt(np.mean(raw_err[on & later] ** 2))


def test_unclipped_or_no_range_is_the_identity_and_the_input_is_untouched():
    _, rate, g = clipped_swing()
    keep = g.copy()
    assert rebuild_clipped_gyro(g, 0.01, math.inf) is g
    assert_allclose(rebuild_clipped_gyro(rate, 0.01, 100.0), rate, rtol=0, atol=0)
    rebuild_clipped_gyro(g, 0.01, 40.0)
    assert np.array_equal(g, keep)
    with pytest.raises(ParamsError, match="gyro_range_dps"):
        FilterParams(gyro_range_dps=0.0)


def test_model_rebuilds_the_identified_saturation_and_the_paper_methods_do_not():
    rec = simulate(RigConfig(profile="swing", duration_s=60.0, seed=5, gyro_range_dps=40.0))
    log = rec.to_log()
    ident = Identified(SensorModel("moving_average", delay_s=0.2, window_s=0.6),
                       {"sample_rate_hz": 100.0, "gyro_saturation_dps": float(np.abs(log.gyro_dps).max())})
    assert math.isfinite(resolve_params("model", log, ident).gyro_range_dps)
    assert math.isinf(resolve_params("paper", log, ident).gyro_range_dps)
    p = resolve_params("model", log, ident)
    direct = run_method("model", dataclasses.replace(log, gyro_dps=rebuild_clipped_gyro(log.gyro_dps, log.dt_s, p.gyro_range_dps)),
                        dataclasses.replace(p, gyro_range_dps=math.inf), ident.sensor)
    via = run_method("model", log, p, ident.sensor)
    assert_allclose(via.theta_deg, direct.theta_deg, atol=1e-12)
    assert via.params["gyro_range_dps"] == p.gyro_range_dps
    # and it pays: the same filter without the rebuild is clearly worse on this 60 deg/s swing
    p = dataclasses.replace(p, q_angle_deg2=1e-3, A1_deg2=0.05)
    rms = {}
    for rng in (p.gyro_range_dps, math.inf):
        e = run_method("model", log, dataclasses.replace(p, gyro_range_dps=rng), ident.sensor).theta_deg - log.encoder_deg
        rms[rng] = np.sqrt(np.mean(e[200:] ** 2))
    assert rms[p.gyro_range_dps] < 0.85 * rms[math.inf]


def test_the_lag_compensation_never_differentiates_the_integral_corrections():
    # At 1 kHz a stretch's correction is a ~1000 deg/s one-sample impulse; through the lag's
    # derivative it would be a 10 deg one-sample spike of the angle.
    fs, lag = 1000.0, 0.01
    t, rate, g = clipped_swing(fs=fs, rail=40.0, noise=0.05, seconds=12.0)
    log = Log.from_arrays(np.cumsum(rate) / fs, g, fs, encoder_deg=np.cumsum(rate) / fs)
    p = FilterParams(gyro_range_dps=40.0, gyro_lag_s=lag)
    from tiltlog.filters import compensate_gyro_lag, rebuild_clipped_gyro_parts

    def spike(theta):  # a one-sample excursion that comes straight back
        d = np.diff(theta)
        return float(np.max(np.minimum(np.abs(d[:-1]), np.abs(d[1:])) * (np.sign(d[:-1]) != np.sign(d[1:]))))

    theta = run_method("gyro", log, p).theta_deg
    assert spike(theta) < 0.2                             # 60 deg/s at 1 kHz moves 0.06 deg per sample
    naive = compensate_gyro_lag(rebuild_clipped_gyro(g, 1 / fs, 40.0), 1 / fs, lag)
    assert spike(run_method("gyro", dataclasses.replace(log, gyro_dps=naive), FilterParams()).theta_deg) > 2.0

    r, c = rebuild_clipped_gyro_parts(g, 1 / fs, 40.0)
    assert_allclose(r + c, rebuild_clipped_gyro(g, 1 / fs, 40.0), rtol=0, atol=0)
    expect = run_method("gyro", dataclasses.replace(log, gyro_dps=compensate_gyro_lag(r, 1 / fs, lag) + c),
                        FilterParams()).theta_deg
    assert_allclose(theta, expect, rtol=0, atol=1e-12)


def test_the_acceleration_term_differentiates_the_rate_not_the_integral_corrections():
    # theta'' for the tilt's dynamic-acceleration term is the gyro's derivative: a rebuilt peak's
    # one-sample integral correction would put a doublet of +-I/dt into it
    from tiltlog.filters import compensate_gyro_lag, rebuild_clipped_gyro_parts
    from tiltlog.filters.inputs import remove_dynamic_acceleration
    from tiltlog.filters.lagmodel import model_kalman

    fs = 1000.0
    t, rate, g = clipped_swing(fs=fs, rail=40.0, noise=0.05, seconds=12.0)
    theta = np.cumsum(rate) / fs
    sensor = SensorModel("moving_average", delay_s=0.2, window_s=0.6, accel_s2=0.005)
    tilt = sensor.apply(theta + 0.005 * np.gradient(np.gradient(theta)) * fs * fs, fs)
    log = Log.from_arrays(tilt, g, fs, encoder_deg=theta)
    p = FilterParams(A1_deg2=0.05, q_angle_deg2=1e-6, q_bias_dps2=1e-10, gyro_range_dps=40.0, gyro_lag_s=0.01)
    r, c = rebuild_clipped_gyro_parts(g, 1 / fs, 40.0)
    r = compensate_gyro_lag(r, 1 / fs, 0.01)
    expect = model_kalman(remove_dynamic_acceleration(tilt, r, 1 / fs, sensor), r + c, 1 / fs, sensor, 0.05, 1e-6, 1e-10)[0]
    assert_allclose(run_method("model", log, p, sensor).theta_deg, expect, rtol=0, atol=1e-12)
