"""The rig simulator: API, determinism, clocks and rates, quantisation, validation, files."""

from __future__ import annotations

from pathlib import Path
from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from tiltlog.errors import ParamsError
from tiltlog.simulate import PROFILES, RigConfig, simulate
from tiltlog.sysid.model import SensorModel

CHANNEL_NAMES = ("tilt", "gyro", "encoder", "truth")


@pytest.fixture(scope="module")
def swing20():
    return simulate(RigConfig(profile="swing", duration_s=20.0, seed=3))


# ---------------------------------------------------------------- determinism
@pytest.mark.parametrize("profile", PROFILES)
def test_same_seed_gives_identical_recording(profile):
    cfg = RigConfig(profile=profile, duration_s=8.0, seed=11, jitter_s=1e-3)
    a, b = simulate(cfg), simulate(cfg)
    for name in CHANNEL_NAMES:
        assert_array_equal(a.channels[name].t_s, b.channels[name].t_s)
        assert_array_equal(a.channels[name].values, b.channels[name].values)


def test_other_seed_gives_other_recording():
    a = simulate(RigConfig(profile="fast", duration_s=8.0, seed=1))
    b = simulate(RigConfig(profile="fast", duration_s=8.0, seed=2))
    assert not np.array_equal(a.channels["gyro"].values, b.channels["gyro"].values)
    assert not np.array_equal(a.channels["truth"].values, b.channels["truth"].values)


def test_components_draw_from_independent_streams():
    """Changing the tilt sensor does not change the motion or the gyro of the same seed."""
    a = simulate(RigConfig(duration_s=8.0, seed=5))
    b = simulate(RigConfig(duration_s=8.0, seed=5, tilt_filter="first_order", tilt_noise_deg=0.3))
    assert_array_equal(a.channels["gyro"].values, b.channels["gyro"].values)
    assert_array_equal(a.channels["truth"].values, b.channels["truth"].values)
    assert not np.array_equal(a.channels["tilt"].values, b.channels["tilt"].values)


# ---------------------------------------------------------------- channels, rates, clocks
def test_each_channel_has_its_own_rate_and_count():
    cfg = RigConfig(duration_s=10.0, gyro_rate_hz=200.0, tilt_poll_rate_hz=50.0, encoder_rate_hz=250.0,
                    truth_rate_hz=500.0, sim_rate_hz=3000.0)
    rec = simulate(cfg)
    expected = {"gyro": 200.0, "tilt": 50.0, "encoder": 250.0, "truth": 500.0}
    assert set(rec.channels) == set(CHANNEL_NAMES)
    for name, rate in expected.items():
        ch = rec.channels[name]
        assert ch.name == name
        assert ch.t_s.shape == ch.values.shape == (int(10.0 * rate),)
        assert ch.t_s[0] == 0.0 and ch.t_s[-1] < 10.0
        assert_allclose(np.diff(ch.t_s), 1.0 / rate, rtol=1e-9)
    assert rec.channels["tilt"].unit == "deg" and rec.channels["gyro"].unit == "deg/s"


def test_tilt_is_polled_at_the_log_rate_but_updates_at_75_hz():
    """Polled at 100 Hz, the 75 Hz sensor repeats (holds) a quarter of its samples."""
    cfg = RigConfig(profile="swing", duration_s=20.0, tilt_resolution_deg=0.0)  # noise makes every update new
    tilt = simulate(cfg).channels["tilt"]
    assert_allclose(np.diff(tilt.t_s), 0.01, rtol=1e-9)
    changes = np.count_nonzero(np.diff(tilt.values) != 0)
    assert abs(changes - 75 * 20) <= 2
    held_fraction = 1 - changes / (tilt.values.size - 1)
    assert_allclose(held_fraction, 0.25, atol=0.002)


def test_faster_polling_repeats_more_but_still_75_new_values_per_second():
    cfg = RigConfig(profile="fast", duration_s=10.0, tilt_poll_rate_hz=400.0, tilt_resolution_deg=0.0)
    tilt = simulate(cfg).channels["tilt"]
    assert tilt.values.size == 4000
    assert abs(np.count_nonzero(np.diff(tilt.values) != 0) - 750) <= 2


def test_jitter_makes_steps_irregular_but_increasing():
    rec = simulate(RigConfig(duration_s=10.0, jitter_s=1e-3, seed=2))
    for name in CHANNEL_NAMES:
        steps = np.diff(rec.channels[name].t_s)
        assert np.all(steps > 0)
        assert_allclose(np.median(steps), 0.01, atol=2e-4)
        # difference of two independent N(0, 1 ms) draws (clipping at 4.5 ms hardly matters)
        assert_allclose(np.std(steps), np.sqrt(2) * 1e-3, rtol=0.1)


def test_truth_and_encoder_agree_to_half_a_count(swing20):
    enc, truth = swing20.channels["encoder"], swing20.channels["truth"]
    assert_array_equal(enc.t_s, truth.t_s)  # same rate, no jitter: same instants
    assert np.max(np.abs(enc.values - truth.values)) <= 360 / 4000 / 2 + 1e-9


# ---------------------------------------------------------------- quantisation
def test_tilt_output_is_quantised_to_its_resolution(swing20):
    v = swing20.channels["tilt"].values
    assert_allclose(v / 0.1, np.round(v / 0.1), atol=1e-6)
    steps = np.abs(np.diff(v))
    assert_allclose(steps[steps > 0].min(), 0.1, atol=1e-9)


def test_whole_degree_tilt_registers():
    v = simulate(RigConfig(duration_s=5.0, tilt_resolution_deg=1.0)).channels["tilt"].values
    assert_array_equal(v, np.round(v))


def test_encoder_is_quantised_to_counts(swing20):
    v = swing20.channels["encoder"].values
    counts = v * 4000 / 360
    assert_allclose(counts, np.round(counts), atol=1e-6)


def test_gyro_is_a_10_bit_adc_reading_through_eq_2(swing20):
    """omega = (V - V0) / scale with V = code * Vref / 2**10 and integer codes (eq. 2)."""
    cfg = swing20.config
    omega = swing20.channels["gyro"].values
    code = (cfg.gyro_zero_rate_v + cfg.gyro_scale_v_per_dps * omega) / (cfg.adc_vref_v / 1024)
    assert_allclose(code, np.round(code), atol=1e-6)
    assert code.min() >= 0 and code.max() <= 1023
    steps = np.abs(np.diff(omega))
    assert_allclose(steps[steps > 0].min(), 5.0 / 1024 / 0.02667, rtol=1e-9)  # 0.183 deg/s
    assert_allclose(cfg.gyro_lsb_dps, 5.0 / 1024 / 0.02667)


def test_tilt_is_clipped_to_85_degrees():
    rec = simulate(RigConfig(profile="one-direction", duration_s=12.0, amplitude_deg=89.0, tilt_filter="none",
                             tilt_delay_s=0.0, lever_arm_m=0.0))
    assert rec.channels["truth"].values.max() > 85.0
    assert rec.channels["tilt"].values.max() == pytest.approx(85.0)


# ---------------------------------------------------------------- sensor_model
def test_default_sensor_model_is_the_cmps10_buffer_plus_delay():
    model = RigConfig().sensor_model()
    accel = 0.05 / 9.80665  # the accelerometer 5 cm from the pivot: tilt ~ theta + (r / g) theta''
    assert model == SensorModel("moving_average", delay_s=0.2, window_s=0.6, accel_s2=accel)
    assert model.group_delay_s == pytest.approx(0.5)


def test_iir_sensor_models_carry_the_half_update_of_the_hold():
    half_update = 0.5 / 75
    fo = RigConfig(tilt_filter="first_order", tilt_bandwidth_hz=0.16).sensor_model()
    assert fo.kind == "first_order" and fo.delay_s == pytest.approx(0.2 + half_update)
    assert fo.bandwidth_hz == pytest.approx(0.16)
    so = RigConfig(tilt_filter="second_order", tilt_bandwidth_hz=0.5, tilt_zeta=0.5).sensor_model()
    assert so.bandwidth_hz == pytest.approx(0.5) and so.zeta == 0.5
    assert RigConfig(tilt_filter="none", lever_arm_m=0.0).sensor_model() == SensorModel("none", delay_s=0.2 + half_update)


def test_moving_average_window_is_whole_updates():
    assert RigConfig(tilt_window_s=0.5).sensor_model().window_s == pytest.approx(38 / 75)  # round(37.5) = 38


# ---------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"profile": "spin"}, "unknown profile"),
        ({"tilt_filter": "kalman"}, "unknown tilt filter"),
        ({"duration_s": -1.0}, "duration_s must be > 0"),
        ({"gyro_rate_hz": float("nan")}, "finite"),
        ({"tilt_noise_deg": -0.1}, "tilt_noise_deg must be >= 0"),
        ({"profile": "fast", "amplitude_deg": 10.0}, "does not apply"),
        ({"amplitude_deg": 95.0}, "amplitude_deg"),
        ({"gyro_adc_bits": 10.5}, "integer"),
        ({"sim_rate_hz": 200.0}, "sim_rate_hz"),
        ({"jitter_s": 0.01}, "jitter_s"),
        ({"tilt_window_s": 0.001}, "shorter than one internal update"),
    ],
)
def test_bad_parameters_raise_params_error(kwargs, words):
    with pytest.raises(ParamsError, match=words):
        RigConfig(**kwargs)


def test_replace_validates_too():
    with pytest.raises(ParamsError):
        replace(RigConfig(), encoder_cpr=0)


# ---------------------------------------------------------------- Log and files (need tiltlog.io)
def test_to_log_puts_channels_on_the_gyro_clock(swing20):
    log = swing20.to_log()
    assert log.sample_rate_hz == pytest.approx(100.0)
    assert log.n_samples == pytest.approx(2000, abs=1)
    assert_allclose(log.gyro_dps[:1999], swing20.channels["gyro"].values[:1999], atol=1e-9)
    assert_allclose(log.truth_deg[:1999], swing20.channels["truth"].values[:1999], atol=1e-9)
    assert log.channels["tilt"].rate_hz == pytest.approx(100.0)


def test_to_log_marks_only_the_75_hz_updates_as_new():
    cfg = RigConfig(profile="swing", duration_s=20.0, tilt_resolution_deg=0.0)  # every update differs
    log = simulate(cfg).to_log()
    assert np.count_nonzero(log.tilt_new) == pytest.approx(75 * 20, abs=3)
    # With the default 0.1 deg quantisation some updates repeat a value; the rhythm still holds.
    quantised = simulate(RigConfig(profile="swing", duration_s=20.0)).to_log()
    assert log.channels["tilt"].update_rate_hz == pytest.approx(75.0, rel=0.02)
    assert np.count_nonzero(quantised.tilt_new) == pytest.approx(75 * 20, rel=0.05)


@pytest.mark.parametrize("jitter_s", [0.0, 1e-3])
@pytest.mark.parametrize("fmt, suffix", [("csv", ".csv"), ("mcap", ".mcap"), ("ros2", ".mcap")])
def test_file_round_trip_gives_back_the_channels(tmp_path, fmt, suffix, jitter_s):
    from tiltlog.io import read_channels

    rec = simulate(RigConfig(profile="fast", duration_s=5.0, seed=9, jitter_s=jitter_s, tilt_poll_rate_hz=75.0))
    path = tmp_path / f"fast_{fmt}{suffix}"
    rec.write(path, fmt)
    back, _, warnings = read_channels(path)
    assert not warnings
    assert set(back) == set(rec.channels)
    for name, ch in rec.channels.items():
        # MCAP stores integer nanoseconds; ROS 2 messages carry rad and rad/s
        assert_allclose(back[name].t_s - back[name].t_s[0] + ch.t_s[0], ch.t_s, atol=1e-9, err_msg=name)
        assert_allclose(back[name].values, ch.values, rtol=1e-12, atol=1e-12, err_msg=name)


def test_csv_and_ros2_files_give_the_same_log(tmp_path):
    from tiltlog.io import load_log

    rec = simulate(RigConfig(profile="swing", duration_s=5.0, seed=9))
    rec.write(tmp_path / "a.csv", "csv")
    rec.write(tmp_path / "a.mcap", "ros2")
    a, b = load_log(tmp_path / "a.csv"), load_log(tmp_path / "a.mcap")
    for field in ("t_s", "tilt_deg", "gyro_dps", "encoder_deg", "truth_deg", "tilt_new"):
        assert_allclose(getattr(a, field), getattr(b, field), rtol=1e-12, atol=1e-9, err_msg=field)


SAMPLE_LOGS = Path(__file__).resolve().parent.parent / "sample_logs"


@pytest.mark.parametrize("profile", PROFILES)
def test_shipped_sample_logs_are_what_the_simulator_makes(profile):
    """sample_logs/ is regenerated by scripts/make_sample_logs.sh; this fails when it is stale."""
    from tiltlog.io import read_channels

    rec = simulate(RigConfig(profile=profile, duration_s=60.0, seed=0))
    name = profile.replace("-", "_")
    for suffix in (".csv", ".mcap"):
        path = SAMPLE_LOGS / (name + suffix)
        assert path.stat().st_size < 2_000_000
        back, _, _ = read_channels(path)
        for ch, raw in rec.channels.items():
            assert_allclose(back[ch].t_s, raw.t_s, atol=1e-9, err_msg=f"{path.name}:{ch}")
            assert_allclose(back[ch].values, raw.values, rtol=1e-12, atol=1e-12, err_msg=f"{path.name}:{ch}")
    assert f"tiltlog simulate {profile} --duration-s 60 --seed 0 -o sample_logs/{name}.csv" in (
        SAMPLE_LOGS / "README.md").read_text()
