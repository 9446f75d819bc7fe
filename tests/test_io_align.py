"""align_channels: grid, hold/interpolation, tilt_new, saturation, cleaning, errors."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from test_io_helpers import make_raw
from tiltlog.log import TimeSource
from tiltlog.errors import ChannelNotFound, LogFormatError, LogTooShort
from tiltlog.io.align import align_channels, gyro_saturation, new_samples
from tiltlog.log import RawChannel


def test_rate_override_and_span():
    raw = make_raw(seed=1, dur_s=4.0)
    raw["encoder"] = RawChannel("encoder", raw["encoder"].t_s + 0.5, raw["encoder"].values)  # starts late
    log = align_channels(raw, rate_hz=200.0)  # not the gyro's 500 Hz: a resampled grid, the inputs held
    assert log.sample_rate_hz == 200.0
    assert_allclose(np.diff(log.t_s), 0.005, rtol=1e-9)
    t0 = 0.5  # the grid starts where every channel has data
    i = np.searchsorted(raw["gyro"].t_s, log.t_s + t0 + 1e-12, side="right") - 1
    assert_allclose(log.gyro_dps, raw["gyro"].values[i], rtol=0)
    assert_allclose(log.encoder_deg, np.interp(log.t_s + t0, raw["encoder"].t_s, raw["encoder"].values), rtol=1e-12)
    i = np.searchsorted(raw["tilt"].t_s, log.t_s + t0 + 1e-12, side="right") - 1
    assert_allclose(log.tilt_deg, raw["tilt"].values[i], rtol=0)


def test_encoder_optional():
    raw = make_raw(seed=1, dur_s=3.0, channels=("tilt", "gyro"))
    log = align_channels(raw)
    assert log.encoder_deg is None and not log.has_encoder
    assert set(log.channels) == {"tilt", "gyro"}


def test_missing_required_channel_lists_channels():
    raw = make_raw(seed=1, dur_s=3.0, channels=("tilt", "encoder"))
    with pytest.raises(ChannelNotFound, match="required channel.*gyro missing; channels found: encoder, tilt"):
        align_channels(raw)


def test_equal_tilt_values_at_the_sensor_rate_are_new():
    t = np.arange(0, 3, 1 / 75)
    v = np.where(t < 1.5, np.round(10 * np.sin(t), 1), 4.2)  # at rest from 1.5 s: the value repeats
    new, period = new_samples(t, v)
    assert period == pytest.approx(1 / 75)
    assert new.all()


def test_held_tilt_on_a_fast_clock_is_new_once_per_update():
    t = np.arange(0, 3, 1 / 1000)
    upd = np.floor(t * 75)  # a 75 Hz sensor read at 1 kHz
    v = np.where(t < 1.5, np.round(10 * np.sin(upd / 75), 2), 4.2)
    new, period = new_samples(t, v)
    assert period == pytest.approx(1 / 75, rel=0.01)
    moving, rest = new[t < 1.5], new[t >= 1.5]
    assert moving.sum() == pytest.approx(1.5 * 75, abs=2)
    assert rest.sum() == pytest.approx(1.5 / period, abs=2)  # a rest keeps its update rhythm


def test_gyro_saturation_found_and_not_invented():
    t = np.arange(0, 10, 0.002)
    w = 120 * np.sin(2 * np.pi * 0.5 * t)
    frac, level = gyro_saturation(np.clip(w, -75, 75), rate_hz=500.0)
    expected = np.mean(np.abs(w) >= 75)
    assert level == 75.0
    assert frac == pytest.approx(expected, abs=0.002)
    assert gyro_saturation(w * 0.5) == (0.0, None)
    rng = np.random.default_rng(0)
    assert gyro_saturation(np.round(60 * np.sin(2 * np.pi * t) + rng.normal(0, 0.3, t.size), 1))[1] is None


def test_saturation_reported_in_log():
    raw = make_raw(seed=2, dur_s=4.0, channels=("tilt", "gyro"))
    g = raw["gyro"]
    raw["gyro"] = RawChannel("gyro", g.t_s, np.clip(g.values * 3, -75, 75))
    log = align_channels(raw)
    assert log.gyro_saturation_dps == 75.0
    assert log.gyro_saturation_fraction > 0.05
    assert any("saturates at about 75 deg/s" in w for w in log.warnings)


def test_nan_samples_dropped_and_warned():
    raw = make_raw(seed=2, dur_s=4.0, channels=("tilt", "gyro"))
    v = raw["gyro"].values.copy()
    v[100:130] = np.nan
    raw["gyro"] = RawChannel("gyro", raw["gyro"].t_s, v)
    log = align_channels(raw)
    assert any(w.startswith("gyro: 30 non-finite (NaN) sample(s) dropped") for w in log.warnings)
    assert np.isfinite(log.gyro_dps).all()


def test_backwards_in_memory_is_error_with_index():
    raw = make_raw(seed=2, dur_s=4.0, channels=("tilt", "gyro"))
    t = raw["gyro"].t_s.copy()
    t[1000:] -= 0.5
    raw["gyro"] = RawChannel("gyro", t, raw["gyro"].values)
    with pytest.raises(LogFormatError, match=r"time goes backwards in channel gyro at sample 1000"):
        align_channels(raw)


def test_too_short_and_no_overlap():
    raw = make_raw(seed=2, dur_s=1.5, channels=("tilt", "gyro"))
    with pytest.raises(LogTooShort, match="log too short"):
        align_channels(raw)
    raw = make_raw(seed=2, dur_s=3.0, channels=("tilt", "gyro"))
    raw["tilt"] = RawChannel("tilt", raw["tilt"].t_s + 10, raw["tilt"].values)
    with pytest.raises(LogTooShort, match="do not overlap"):
        align_channels(raw)
    with pytest.raises(LogTooShort, match="1 usable sample"):
        align_channels({"tilt": RawChannel("tilt", np.zeros(1), np.zeros(1)), "gyro": raw["gyro"]})


def test_reader_warnings_come_first_and_metadata_copied():
    raw = make_raw(seed=2, dur_s=3.0, channels=("tilt", "gyro"))
    log = align_channels(raw, source="x.csv", time_source=TimeSource("column", "t", "s"), warnings=["reader said so"])
    assert log.warnings[0] == "reader said so"
    assert (log.source, log.time_source) == ("x.csv", TimeSource("column", "t", "s"))


def test_quantised_smooth_peak_is_not_saturation():
    # A slow swing read by a 10-bit ADC (0.183 deg/s steps): the top code repeats for several
    # samples at every peak, but the rate enters and leaves it gently -- no clipping.
    t = np.arange(0, 60, 0.01)
    lsb = 0.183
    slow = np.round(24 * np.sin(2 * np.pi * 0.1 * t) / lsb) * lsb
    assert gyro_saturation(slow, rate_hz=100.0) == (0.0, None)
    clipped = np.round(np.clip(90 * np.sin(2 * np.pi * 0.5 * t), -75, 75) / lsb) * lsb
    frac, level = gyro_saturation(clipped, rate_hz=100.0)
    assert level == pytest.approx(75, abs=lsb) and frac > 0.05
