"""The gyro's own lag, identified against the encoder on simulated rigs with known gyro bandwidth."""

import math

import pytest

from tiltlog.simulate import RigConfig, simulate
from tiltlog.sysid.gyro_lag import estimate_gyro_lag
from tiltlog.sysid.identify import identify
from tiltlog.sysid.signals import prepare


@pytest.mark.parametrize("bandwidth_hz, rate_hz, seed", [(8.0, 200.0, 1), (16.0, 100.0, 2), (30.0, 500.0, 3)])
def test_gyro_lag_matches_the_simulated_low_pass(bandwidth_hz, rate_hz, seed):
    cfg = RigConfig(profile="fast", duration_s=60.0, seed=seed, gyro_bandwidth_hz=bandwidth_hz,
                    gyro_rate_hz=rate_hz, encoder_rate_hz=rate_hz, truth_rate_hz=rate_hz,
                    sim_rate_hz=max(2400.0, 12 * rate_hz))
    lag = estimate_gyro_lag(prepare(simulate(cfg).to_log()))
    truth = 1.0 / (2 * math.pi * bandwidth_hz)
    assert lag.n_bins >= 5
    assert lag.lag_s == pytest.approx(truth, rel=0.1, abs=0.5e-3)


@pytest.mark.parametrize("profile, range_dps, bandwidth_hz, seed", [
    ("swing", 40.0, 16.0, 1), ("swing", 30.0, 8.0, 2), ("fast", 40.0, 16.0, 3), ("fast", 50.0, 30.0, 1),
])
def test_gyro_lag_of_a_gyro_that_clips_every_half_period(profile, range_dps, bandwidth_hz, seed):
    # 20-50 % of the samples on the rails: no clean 8 s stretch for a spectrum, the time-domain fit answers
    cfg = RigConfig(profile=profile, duration_s=90.0, seed=seed, gyro_range_dps=range_dps,
                    gyro_bandwidth_hz=bandwidth_hz, sim_rate_hz=2400.0)
    prep = prepare(simulate(cfg).to_log())
    assert prep.saturation_fraction > 0.1
    lag = estimate_gyro_lag(prep)
    truth = 1.0 / (2 * math.pi * bandwidth_hz)
    assert lag.lag_s == pytest.approx(truth, rel=0.1, abs=0.5e-3)


def test_no_encoder_no_gyro_lag():
    log = simulate(RigConfig(profile="fast", duration_s=40.0, seed=5)).to_log()
    from dataclasses import replace

    ident = identify(replace(log, encoder_deg=None))
    assert math.isnan(ident.gyro_lag_s)
    assert ident.to_dict()["gyro_lag_s"] is None
