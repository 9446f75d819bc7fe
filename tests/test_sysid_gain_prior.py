"""The output-error fit's prior on the tilt's static gain, and the unit-gain restart (sysid.refine)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from tiltlog.sysid.identify import identify
from tiltlog.sysid.model import SensorModel
from tiltlog.sysid.refine import _unit_gain_start

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "studies"))
from sysid_coverage import make_case  # noqa: E402  (the coverage study's seeded first-order rigs)


@pytest.mark.parametrize("kind, m", [
    ("first_order", SensorModel("first_order", delay_s=0.36, tau_s=0.14, accel_s2=0.007)),
    ("second_order", SensorModel("first_order", delay_s=0.6, tau_s=0.2)),
    ("moving_average", SensorModel("moving_average", delay_s=0.6, window_s=0.3)),
])
def test_the_unit_gain_start_has_the_same_response_at_the_motions_frequency(kind, m):
    g, f = 0.6, 0.49
    new = _unit_gain_start(kind, m, g, f)
    assert new is not None and new.kind == kind and new.accel_s2 == m.accel_s2
    want = g * m.lag_response(np.array([f]))[0] * np.exp(-2j * np.pi * f * m.delay_s)
    got = new.lag_response(np.array([f]))[0] * np.exp(-2j * np.pi * f * new.delay_s)
    assert abs(got - want) < 1e-9
    assert new.bandwidth_hz < m.bandwidth_hz          # the attenuation went into the lag
    assert _unit_gain_start(kind, m, 1.5, f) is None   # no lag attenuates by more than 1


@pytest.mark.parametrize("case", [0, pytest.param(24, marks=pytest.mark.slow), pytest.param(51, marks=pytest.mark.slow)])
def test_a_swing_of_a_slow_first_order_sensor_is_split_right(case):
    """Coverage cases that were 5-19 samples off with the gain free (a swing, 20 s): with the prior and the
    restart the pure delay is within 2 samples, the bandwidth within 15 %, and the fitted gain is ~1."""
    cfg, log, truth = make_case(case, 20.0)
    assert cfg.profile == "swing"
    ident = identify(log)
    assert abs(ident.delay_s - truth["delay_s"]) * log.sample_rate_hz <= 2
    assert abs(ident.bandwidth_hz / truth["bandwidth_hz"] - 1) <= 0.15
    lo, hi = ident.intervals["delay_s"]
    assert lo <= truth["delay_s"] <= hi
    from tiltlog.sysid.output_error import gain_offset

    st = ident.refined.stretches[0]
    g, _, w = gain_offset(st.pred(ident.model), st, st.use)
    assert w > 0 and abs(g - 1) < 0.05 and math.isfinite(g)
