"""Seconds <-> samples: the rate form and the period form agree, also at half-samples, and every module that
turns the sensor's delay into samples gets the same count."""

from __future__ import annotations

import numpy as np
import pytest

from tiltlog.filters import default_params
from tiltlog.filters.lagmodel import delay_in_samples, window_length
from tiltlog.sysid.identification import Identified
from tiltlog.sysid.model import SensorModel
from tiltlog.timebase import to_samples, to_samples_dt, to_seconds

RATES_HZ = [30.0, 50.0, 60.0, 75.0, 80.0, 100.0, 125.0, 200.0, 250.0, 333.0, 400.0, 500.0, 1000.0, 1024.0]


def test_plain_rounding_forms_differ_at_a_half_sample():
    # why the helper exists: 0.47 s at 50 Hz is 23 samples by one form and 24 by the other
    assert int(round(0.47 / (1 / 50))) == 23 and int(round(0.47 * 50)) == 24


@pytest.mark.parametrize("fs", RATES_HZ)
def test_rate_and_period_forms_agree_on_a_grid_of_durations(fs):
    dt = 1.0 / fs
    ks = np.arange(4000)
    for x in np.concatenate([(ks + 0.5) / fs, ks / fs, ks / 1000.0, (ks + 0.5) / 1000.0]):
        assert to_samples(x, fs) == to_samples_dt(x, dt)


def test_half_samples_round_to_even_and_other_values_to_nearest():
    assert [to_samples(x, 1.0) for x in (0.5, 1.5, 2.5, 23.5)] == [0, 2, 2, 24]
    assert to_samples(0.47, 50) == to_samples_dt(0.47, 0.02) == 24
    assert to_samples(0.2049, 100) == 20 and to_samples(0.2051, 100) == 21
    assert to_samples(0.0, 100) == 0 and to_seconds(50, 100) == 0.5


def test_the_model_filter_default_delay_and_identification_count_one_delay_alike():
    # at a half-sample tie the model filter's N, its window, SensorModel.apply's shift, the default
    # delay N and Identified's counts were computed by different forms and could disagree by one
    fs, dt = 50.0, 1.0 / 50.0
    sensor = SensorModel("moving_average", delay_s=0.47, window_s=0.13)  # 23.5 and 6.5 samples
    n, L = delay_in_samples(sensor, dt), window_length(sensor, dt)
    assert (n, L) == (to_samples(0.47, fs), to_samples(0.13, fs)) == (24, 6)
    x = np.zeros(200)
    x[50] = 1.0
    y = SensorModel("moving_average", delay_s=0.47, window_s=dt).apply(x, fs)  # a one-sample window: a pure shift
    assert int(np.argmax(y)) == 50 + n
    ident = Identified(SensorModel("first_order", delay_s=0.47, tau_s=0.0), {})

    class _Log:
        dt_s = dt
        sample_rate_hz = fs

    assert default_params(_Log(), ident.sensor).delay_samples == ident.group_delay_samples(fs) == 24
