"""identify() on freshly simulated logs with known truth (tests/sysid_sim.py): the issue's accuracy targets.

Targets: pure delay within +-1 sample, -3 dB bandwidth within +-10 % (first and second order),
the right family, group delay within +-2 samples; without an encoder the delay within +-2 samples.
The truth's delay includes the hold's mean age for held tilts (see sysid_sim).
"""

import json

import numpy as np
import pytest

from sysid_sim import simulate_log
from tiltlog.errors import NotIdentifiable
from tiltlog.log import Log
from tiltlog.sysid.identify import Identification, Identified, identify
from tiltlog.sysid.model import SensorModel

FO = SensorModel("first_order", delay_s=0.05, tau_s=0.3)
FO_SLOW = SensorModel("first_order", delay_s=0.12, tau_s=1.0)  # the paper's 0.16 Hz
SO = SensorModel("second_order", delay_s=0.03, f0_hz=1.0, zeta=0.7)
SO_CRIT = SensorModel("second_order", delay_s=0.08, f0_hz=2.0, zeta=1.0)
MA = SensorModel("moving_average", delay_s=0.02, window_s=0.6)  # CMPS10-like: 45 samples at 75 Hz
MA_SHORT = SensorModel("moving_average", delay_s=0.1, window_s=0.3)

# The slowest cases (1 kHz, a 600 s log, clipping) are `slow`: the default run keeps one of each family.
SLOW_CASES = {"fo-1kHz", "fo-slow-held25", "fo-slow-200Hz", "so-held50", "so-1kHz-sat", "ma-held75-jitter"}
CASES = [
    # id, model, seed, simulate_log options
    ("fo-100Hz", FO, 1, dict(rate_hz=100)),
    ("fo-1kHz", FO, 2, dict(rate_hz=1000)),
    # a 1 s lag: group delay +-2 samples at 1 kHz is 0.2 % of tau -- needs a longer log
    ("fo-slow-held25", FO_SLOW, 3, dict(rate_hz=1000, tilt_update_hz=25, duration_s=600)),
    ("fo-slow-200Hz", FO_SLOW, 4, dict(rate_hz=200, jitter=0.6)),
    ("so-500Hz-jitter", SO, 5, dict(rate_hz=500, jitter=0.8)),
    ("so-held50", SO_CRIT, 6, dict(rate_hz=250, tilt_update_hz=50)),
    ("so-1kHz-sat", SO, 7, dict(rate_hz=1000, gyro_clip_dps=75.0, loud=(0.2, 0.4, 3.0))),
    ("ma-held75-jitter", MA, 8, dict(rate_hz=1000, tilt_update_hz=75, jitter=0.5)),
    ("ma-200Hz", MA_SHORT, 9, dict(rate_hz=200)),
    ("ma-held30", MA, 10, dict(rate_hz=300, tilt_update_hz=30)),
]


def _check(ident, truth, delay_tol_samples, bw=True, kind=True):
    got_d = ident.delay_s * truth.rate_hz
    assert abs(got_d - truth.delay_samples) <= delay_tol_samples, (got_d, truth.delay_samples)
    assert abs(ident.delay_samples - round(truth.delay_samples)) <= delay_tol_samples
    assert abs(ident.group_delay_s * truth.rate_hz - truth.group_delay_samples) <= 2.0
    if kind:
        assert ident.model.kind == truth.model.kind, ident.fit.candidates
    if bw and truth.model.kind in ("first_order", "second_order"):
        assert ident.bandwidth_hz == pytest.approx(truth.model.bandwidth_hz, rel=0.10)


@pytest.mark.parametrize("name, model, seed, kw", [pytest.param(*c, id=c[0], marks=[pytest.mark.slow] * (c[0] in SLOW_CASES))
                                                     for c in CASES])
def test_identify_with_encoder_meets_targets(name, model, seed, kw):
    log, truth = simulate_log(seed, model, **kw)
    ident = identify(log)
    assert ident.reference == "encoder"
    _check(ident, truth, delay_tol_samples=1.0)
    assert 0.0 < ident.quality <= 1.0
    assert abs(ident.fit.gain - 1.0) < 0.05


NO_ENCODER = [
    ("fo-gyro-1kHz", FO, 11, dict(rate_hz=1000)),
    ("so-gyro-held50", SO, 12, dict(rate_hz=500, tilt_update_hz=50, jitter=0.5)),
    ("ma-gyro-held75", MA, 13, dict(rate_hz=750, tilt_update_hz=75)),
    ("fo-gyro-sat-part", FO, 14, dict(rate_hz=1000, gyro_clip_dps=75.0, loud=(0.2, 0.4, 3.0))),
]


@pytest.mark.parametrize("name, model, seed, kw", NO_ENCODER, ids=[c[0] for c in NO_ENCODER])
def test_identify_without_encoder_finds_the_delay(name, model, seed, kw):
    log, truth = simulate_log(seed, model, encoder=False, **kw)
    ident = identify(log)
    assert ident.reference == "gyro"
    _check(ident, truth, delay_tol_samples=2.0, bw=False, kind=False)


def test_flipped_gyro_without_encoder_warns_and_still_identifies():
    log, truth = simulate_log(15, SO, rate_hz=200, encoder=False, gyro_sign=-1.0)
    ident = identify(log)
    assert not ident.gyro.sign_ok
    assert any("--unit gyro=-deg/s" in w for w in ident.warnings)
    _check(ident, truth, delay_tol_samples=2.0, bw=False, kind=False)


def test_to_dict_is_json_and_round_trips():
    log, truth = simulate_log(16, FO, rate_hz=200)
    ident = identify(log)
    d = ident.to_dict()
    text = json.dumps(d, allow_nan=False)
    for key in ("sample_rate_hz", "delay_s", "delay_samples", "group_delay_s", "group_delay_samples",
                "bandwidth_hz", "model", "gyro_bias_dps", "gyro_saturation_fraction", "quality", "warnings"):
        assert key in d
    assert d["model"]["kind"] == "first_order" and "tau_s" in d["model"]
    back = Identification.from_dict(json.loads(text))
    assert isinstance(back, Identified)
    assert back.model == ident.model
    assert back.delay_samples() == ident.delay_samples == d["delay_samples"]
    assert back.group_delay_samples() == ident.group_delay_samples
    assert back.bandwidth_hz == pytest.approx(ident.bandwidth_hz, rel=1e-12)
    assert back.to_dict() == {k: d[k] for k in back.to_dict()}
    # a params.toml table drops unknown (None) keys: still readable
    sparse = {k: v for k, v in d.items() if v is not None and k in ("sample_rate_hz", "delay_s", "model")}
    sparse["model"] = {k: v for k, v in d["model"].items() if k != "delay_s"}
    assert Identification.from_dict(sparse).delay_s == pytest.approx(ident.delay_s)


def test_pure_delay_and_group_delay_stay_distinct():
    log, truth = simulate_log(17, FO_SLOW, rate_hz=100)
    ident = identify(log)
    assert ident.group_delay_s - ident.delay_s == pytest.approx(truth.model.tau_s, rel=0.05)
    assert ident.delay.delay_s > ident.delay_s  # the correlation peak is not the pure delay


def _flat_log(n=6000, fs=100.0):
    rng = np.random.default_rng(0)
    tilt = np.round(rng.normal(0, 0.05, n) / 0.1) * 0.1
    return Log.from_arrays(tilt, rng.normal(0, 0.2, n), fs, encoder_deg=np.zeros(n))


def test_constant_tilt_is_not_identifiable():
    log, _ = simulate_log(18, FO, rate_hz=100, duration_s=60)
    flat = Log.from_arrays(np.full(log.n_samples, 2.0), log.gyro_dps, 100.0, encoder_deg=log.encoder_deg)
    with pytest.raises(NotIdentifiable, match="tilt is constant"):
        identify(flat)


def test_no_motion_is_not_identifiable():
    with pytest.raises(NotIdentifiable, match="encoder is constant"):
        identify(_flat_log())


def test_too_short_is_not_identifiable():
    log, _ = simulate_log(19, FO, rate_hz=100, duration_s=60)
    with pytest.raises(NotIdentifiable, match="too short"):
        identify(log.slice(0, 950))          # 9.5 s: under the 10 s identify needs


@pytest.mark.slow
def test_motion_too_slow_for_the_sensor_identifies_the_group_delay_and_warns():
    # one slow sinusoid (0.02 Hz) through a pure delay of 0.35 s: the tilt follows it, but no band around
    # a roll-off is excited -- the group delay is known, its split into pure delay and lag is not
    # (180 s at 50 Hz: the same motion as at 100 Hz, a fifth of the identification time)
    fs, n = 50.0, 9000
    t = np.arange(n) / fs
    rng = np.random.default_rng(21)
    theta = 20 * np.sin(2 * np.pi * 0.02 * t)
    tilt = np.round((20 * np.sin(2 * np.pi * 0.02 * (t - 0.35)) + rng.normal(0, 0.3, n)) / 0.1) * 0.1
    gyro = 20 * 2 * np.pi * 0.02 * np.cos(2 * np.pi * 0.02 * t) + rng.normal(0, 0.2, n)
    log = Log.from_arrays(tilt, gyro, fs, encoder_deg=np.round(theta / 0.02) * 0.02)
    ident = identify(log)
    assert ident.group_delay_s == pytest.approx(0.35, abs=0.01)
    assert ident.excited_band_hz[1] < 0.2
    assert any("cannot be told apart" in w and "record a faster run" in w for w in ident.warnings)


def test_on_the_rig_simulator():
    """tiltlog.simulate (another engineer's simulator, not written for these tests): CMPS10-like sensor."""
    from tiltlog import simulate
    cfg = simulate.RigConfig(profile="swing", duration_s=240.0, seed=1, tilt_filter="moving_average",
                             gyro_rate_hz=200.0, encoder_rate_hz=200.0, lever_arm_m=0.0)
    rec = simulate.simulate(cfg)
    log = rec.to_log()
    truth = rec.sensor_model()
    ident = identify(log)
    fs = log.sample_rate_hz
    assert ident.model.kind == truth.kind
    assert abs(ident.delay_s - truth.delay_s) * fs <= 1.0
    assert abs(ident.group_delay_s - truth.group_delay_s) * fs <= 2.0


@pytest.mark.parametrize("lever_arm_m, seed", [(0.05, 1), pytest.param(0.12, 2, marks=pytest.mark.slow),
                                               pytest.param(0.0, 3, marks=pytest.mark.slow)])
def test_lever_arm_identified_on_the_fast_rig(lever_arm_m, seed):
    from tiltlog.simulate import RigConfig, simulate

    cfg = RigConfig(profile="fast", duration_s=120.0, seed=seed, lever_arm_m=lever_arm_m)
    ident = identify(simulate(cfg).to_log())
    true = cfg.sensor_model()
    assert ident.model.kind == "moving_average"
    assert ident.model.accel_s2 == pytest.approx(true.accel_s2, abs=0.0015)
    assert ident.group_delay_s == pytest.approx(true.group_delay_s, abs=0.02)
