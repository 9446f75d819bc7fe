"""The source's clock, causally (issue 21 item 5).

* every estimate is written at a gyro sample's own time value: a ``millis()`` CSV's integers, a
  float-seconds column's decimals, an MCAP's header / log stamps, exactly;
* no estimate uses an input sample stamped after it: change every input sample after ``t`` and
  the estimate at ``t`` stays bit-identical, for every registered method, on jittered multi-rate
  logs (a ROS 2 MCAP with its topics at their own jittered rates, a CSV with empty cells).
"""

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from cli_run import run
from tiltlog.filters import REGISTRY, default_params, run_method
from tiltlog.io import load_log
from tiltlog.io.align import align_channels
from tiltlog.io.estimates import format_times
from tiltlog.io.writers import write_channels
from tiltlog.log import RawChannel
from tiltlog.simulate import RigConfig, simulate

#: Each channel at its own rate, each sample's time jittered: the multi-rate, multi-topic case.
RATES = dict(gyro_rate_hz=200.0, tilt_rate_hz=40.0, tilt_poll_rate_hz=110.0, encoder_rate_hz=230.0, truth_rate_hz=400.0)


@pytest.fixture(scope="module")
def rec():
    return simulate(RigConfig(profile="swing", duration_s=16.0, seed=21, jitter_s=4e-4, **RATES))


def _changed_after(channels: dict, t_cut_s: float, seed: int = 1) -> dict:
    """Every sample stamped after ``t_cut_s`` changed (times kept): tilt moved by 0.7 deg (its held
    repeats stay repeats, so the sensor's update rhythm is the same), gyro by noise of 3 deg/s."""
    rng = np.random.default_rng(seed)
    out = {}
    for c, ch in channels.items():
        v = ch.values.copy()
        after = ch.t_s > t_cut_s
        v[after] += 0.7 if c == "tilt" else (rng.normal(0.0, 3.0, int(after.sum())) if c == "gyro" else 5.0)
        out[c] = replace(ch, values=v)
    return out


def _cut_before_a_tilt_change(tilt: RawChannel, near_s: float) -> float:
    """A time just before a tilt sample whose value differs from the previous one (so moving every
    later tilt sample by a constant adds no value change at the cut)."""
    i = int(np.searchsorted(tilt.t_s, near_s))
    while tilt.values[i] == tilt.values[i - 1]:
        i += 1
    return float(0.5 * (tilt.t_s[i - 1] + tilt.t_s[i]))


def _assert_future_invariant(path_a, path_b, t_cut_ns: int, sensor, rail_dps: float = float("inf")):
    a, b = load_log(path_a), load_log(path_b)
    np.testing.assert_array_equal(a.t_ns, b.t_ns)                 # the same grid: the gyro's own stamps
    k = int(np.searchsorted(a.t_ns, t_cut_ns, side="right"))     # grid samples at or before the cut
    assert 0.3 * a.n_samples < k < 0.8 * a.n_samples
    params = replace(default_params(a, sensor), gyro_range_dps=rail_dps)
    for name in REGISTRY:
        ea, eb = run_method(name, a, params, sensor), run_method(name, b, params, sensor)
        np.testing.assert_array_equal(ea.theta_deg[:k], eb.theta_deg[:k], err_msg=name)
        if ea.bias_dps is not None:
            np.testing.assert_array_equal(ea.bias_dps[:k], eb.bias_dps[:k], err_msg=name)
        assert not np.array_equal(ea.theta_deg[k:], eb.theta_deg[k:]), name  # the changes do reach it


@pytest.mark.parametrize("fmt", [pytest.param("ros2", marks=pytest.mark.slow), "csv"])
def test_no_estimate_uses_an_input_sample_after_its_time(rec, tmp_path, fmt):
    """Every method, a jittered multi-rate log (ROS 2 MCAP: Imu header stamps, Float64 log times; CSV:
    one row per timestamp of the union, empty cells), every input sample after ``t`` changed."""
    t_cut = _cut_before_a_tilt_change(rec.channels["tilt"], 8.5)
    a, b = tmp_path / f"a.{'mcap' if fmt == 'ros2' else 'csv'}", tmp_path / f"b.{'mcap' if fmt == 'ros2' else 'csv'}"
    write_channels(a, rec.channels, fmt)
    write_channels(b, _changed_after(rec.channels, t_cut), fmt)
    _assert_future_invariant(a, b, int(round(t_cut * 1e9)), rec.sensor_model())  # the files' clock: the simulator's, in ns


def test_no_estimate_uses_an_input_sample_after_its_time_with_a_clipping_gyro(rec, tmp_path):
    """The rail's rebuilt peaks too: a gyro clipped at 0.6 of its peak, the filters told the rail."""
    rail = 0.6 * float(np.abs(rec.channels["gyro"].values).max())
    clipped = {**rec.channels, "gyro": replace(rec.channels["gyro"], values=np.clip(rec.channels["gyro"].values,
                                                                                      -rail, rail))}
    t_cut = _cut_before_a_tilt_change(clipped["tilt"], 8.0)
    changed = _changed_after(clipped, t_cut)
    changed["gyro"] = replace(changed["gyro"], values=np.clip(changed["gyro"].values, -rail, rail))
    write_channels(tmp_path / "a.csv", clipped, "csv")
    write_channels(tmp_path / "b.csv", changed, "csv")
    log = load_log(tmp_path / "a.csv")
    assert log.gyro_saturation_fraction > 0.01
    _assert_future_invariant(tmp_path / "a.csv", tmp_path / "b.csv", int(round(t_cut * 1e9)), rec.sensor_model(),
                             rail_dps=rail)


def test_the_grid_is_the_gyros_own_samples_and_the_tilt_is_held(rec):
    log = rec.to_log()
    g, tilt = rec.channels["gyro"], rec.channels["tilt"]
    t_gyro_ns = np.rint(g.t_s * 1e9).astype(np.int64)
    i0 = int(np.searchsorted(t_gyro_ns, log.t0_ns))
    np.testing.assert_array_equal(log.t_ns, t_gyro_ns[i0 : i0 + log.n_samples])    # every one a gyro stamp
    np.testing.assert_array_equal(log.gyro_dps, g.values[i0 : i0 + log.n_samples])  # the gyro as read
    held = np.searchsorted(np.rint(tilt.t_s * 1e9).astype(np.int64), log.t_ns, side="right") - 1
    np.testing.assert_array_equal(log.tilt_deg, tilt.values[held])                  # latest at or before
    assert log.t_ns.dtype == np.int64 and log.t_rel_ns[0] == 0
    np.testing.assert_array_equal(log.t_s, log.t_rel_ns / 1e9)


def test_a_gyro_gap_is_held_at_its_own_step():
    t = np.arange(0, 8, 0.01)
    t = np.delete(t, np.arange(300, 350))                             # 0.5 s without gyro readings
    raw = {"tilt": RawChannel("tilt", np.arange(0, 8, 0.02), np.sin(np.arange(0, 8, 0.02))),
           "gyro": RawChannel("gyro", t, np.cos(t))}
    log = align_channels(raw)
    assert log.n_samples == 799 and np.all(np.diff(log.t_ns) > 0)         # to 7.98 s, the last tilt sample
    np.testing.assert_allclose(np.diff(log.t_s), 0.01, atol=1e-9)   # the filter's time keeps up with the clock
    np.testing.assert_array_equal(log.gyro_dps[300:350], np.cos(t[299]))  # held, not interpolated from after it
    assert any("gyro: 1 gap(s)" in w and "held" in w for w in log.warnings)


def test_a_rate_near_the_gyros_names_the_loop_and_keeps_its_samples(rec):
    own, named = rec.to_log(), rec.to_log(rate_hz=200.0 * 1.004)
    np.testing.assert_array_equal(own.t_ns, named.t_ns)
    assert named.sample_rate_hz == pytest.approx(200.8) and own.sample_rate_hz == pytest.approx(200.0, rel=1e-3)


def test_format_times_is_exact_decimal_text():
    assert format_times(np.array([9_000_000, 19_000_000, 29_000_000]), "ms") == ["9", "19", "29"]
    assert format_times(np.array([1_700_000_000_123_456_000, -500_000_000]), "s") == ["1700000000.123456", "-0.5"]
    assert format_times(np.array([1_500, 2_000]), "us") == ["1.5", "2"]
    assert format_times(np.array([7]), "ns") == ["7"]


def test_millis_csv_estimate_keeps_the_source_integers(rec, tmp_path):
    """A ``millis()`` log whose clock runs at 100.001 Hz: ``9, 19, 29`` stays ``9, 19, 29``."""
    n = 3000
    steps = np.full(n - 1, 10)
    steps[500::1000] = 9                                               # the MCU's clock runs a little fast
    t_ms = 9 + np.concatenate(([0], np.cumsum(steps)))
    t_s = (t_ms - 9) / 1000
    src = tmp_path / "millis.csv"
    pd.DataFrame({"time_ms": t_ms, "tilt_deg": np.round(np.interp(t_s, rec.channels["tilt"].t_s,
                                                                    rec.channels["tilt"].values), 1),
                  "gyro_dps": np.interp(t_s, rec.channels["gyro"].t_s, rec.channels["gyro"].values),
                  "encoder_deg": np.interp(t_s, rec.channels["encoder"].t_s, rec.channels["encoder"].values)}
                 ).to_csv(src, index=False)
    out = tmp_path / "est.csv"
    run("fuse", src, "--method", "paper", "--delay", "20", "-o", out)
    lines = out.read_text().splitlines()
    assert lines[0].split(",")[0] == "time_ms"
    assert [r.split(",")[0] for r in lines[1:4]] == ["9", "19", "29"]
    np.testing.assert_array_equal(pd.read_csv(out)["time_ms"].to_numpy(), t_ms)


def test_epoch_seconds_csv_estimate_keeps_the_source_decimals(rec, tmp_path):
    """Epoch seconds with 6 decimals (0.24 us apart in float64): written back digit for digit."""
    n = 2400
    rng = np.random.default_rng(4)
    t_us = 1_700_000_000_000_000 + np.cumsum(rng.integers(9_900, 10_100, n))
    text = [f"{u // 1_000_000}.{u % 1_000_000:06d}" for u in t_us.tolist()]
    t_s = (t_us - t_us[0]) / 1e6
    src = tmp_path / "epoch.csv"
    g, tl = rec.channels["gyro"], rec.channels["tilt"]
    rows = [f"{a},{b!r},{c!r}" for a, b, c in zip(text, np.round(np.interp(t_s, tl.t_s, tl.values), 1).tolist(),
                                                  np.interp(t_s, g.t_s, g.values).tolist())]
    src.write_text("time_s,tilt_deg,gyro_dps\n" + "\n".join(rows) + "\n")
    out = tmp_path / "est.csv"
    run("fuse", src, "--method", "cf", "--delay", "20", "-o", out)
    assert [r.split(",")[0] for r in out.read_text().splitlines()[1:]] == [x.rstrip("0").rstrip(".") for x in text]


def test_mcap_estimate_is_stamped_with_every_gyro_stamp(rec, tmp_path):
    """A ROS 2 bag with jittered topics: every estimate at a gyro header stamp, none on a resampled grid."""
    from mcap.reader import make_reader

    from tiltlog import api

    bag = tmp_path / "run.mcap"
    write_channels(bag, rec.channels, "ros2")
    with open(bag, "rb") as f:
        gyro_ns = np.array([m.log_time for _, ch, m in make_reader(f).iter_messages(log_time_order=True)
                            if ch.topic == "/imu/data"])
    out = tmp_path / "est.mcap"
    run("fuse", bag, "--method", "paper", "--delay", "30", "-o", out)
    with open(out, "rb") as f:
        est_ns = np.array([m.log_time for _, _, m in make_reader(f).iter_messages(log_time_order=True)])
    i0 = int(np.searchsorted(gyro_ns, est_ns[0]))
    np.testing.assert_array_equal(est_ns, gyro_ns[i0 : i0 + est_ns.size])
    assert est_ns.size > 0.95 * gyro_ns.size
    result = api.fuse(api.load(bag), "paper", delay_samples=30)      # the same times, typed, for the API
    assert result.t_ns.dtype == np.int64
    np.testing.assert_array_equal(result.t_ns, est_ns)
    np.testing.assert_array_equal(result.to_frame()["log_time_ns"].to_numpy(), est_ns)
