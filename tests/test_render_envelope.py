"""The figures' block-at-a-time passes give the whole-array expressions they replace (small blocks, to cross many)."""

import numpy as np
import pytest
from scipy.ndimage import maximum_filter1d, minimum_filter1d

from tiltlog.render import envelope as env


@pytest.fixture(autouse=True)
def small_blocks(monkeypatch):
    monkeypatch.setattr(env, "BLOCK", 97)   # a prime: blocks end inside buckets and windows


def _whole_array_envelope(t, y, max_points):
    """The envelope of every bucket, the last shorter one included, by a loop over buckets."""
    b = -(-2 * y.size // max_points)
    tt, yy = [], []
    for i0 in range(0, y.size, b):
        seg = y[i0 : i0 + b]
        i, j = sorted((int(np.argmin(seg)), int(np.argmax(seg))))
        tt += [t[i0 + i], t[i0 + j]]
        yy += [seg[i], seg[j]]
    return np.array(tt), np.array(yy)


@pytest.mark.parametrize("n", [1000, 1001, 1999, 5003, 12_345])
def test_envelope_keeps_each_buckets_min_and_max_in_time_order_to_the_end(n):
    rng = np.random.default_rng(n)
    t = np.arange(n) * 1e-3
    y = np.cumsum(rng.normal(size=n))
    ref = rng.normal(size=n)
    tt, yy = env.envelope(t, y, max_points=400, minus=ref)
    et, ey = _whole_array_envelope(t, y - ref, 400)
    assert tt.size <= 400
    np.testing.assert_array_equal(tt, et)
    np.testing.assert_array_equal(yy, ey)
    assert tt[-1] >= t[-1 - (-(-2 * n // 400))]     # the last, shorter bucket is drawn
    assert np.all(np.diff(tt) >= 0)


def test_envelope_of_a_short_series_is_the_series():
    t, y, ref = np.arange(5.0), np.arange(5.0) ** 2, np.ones(5)
    tt, yy = env.envelope(t, y, max_points=10, minus=ref)
    np.testing.assert_array_equal(tt, t)
    np.testing.assert_array_equal(yy, y - 1)


def test_envelope_keeps_a_gap_where_a_bucket_has_a_nan():
    t = np.arange(2000.0)
    y = np.sin(t / 50)
    y[1234] = np.nan
    tt, yy = env.envelope(t, y, max_points=200)
    assert np.isnan(yy).sum() == 2 and set(tt[np.isnan(yy)]) == {1234.0}


@pytest.mark.parametrize("k", [1, 7, 250])
def test_largest_change_start_is_the_argmax_of_the_moving_sum_of_steps(k):
    rng = np.random.default_rng(k)
    x = np.cumsum(rng.normal(size=3001) * np.linspace(0.1, 1.0, 3001) ** 2 * rng.uniform(0, 1, 3001))
    c = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(x)))])
    assert env.largest_change_start(x, k) == int(np.argmax(c[k:] - c[:-k]))


@pytest.mark.parametrize("k", [1, 8, 251])
def test_largest_range_start_is_the_argmax_of_the_moving_range(k):
    rng = np.random.default_rng(k)
    x = np.cumsum(rng.normal(size=2999))
    whole = maximum_filter1d(x, k) - minimum_filter1d(x, k)
    assert env.largest_range_start(x, k) == int(np.argmax(whole))


def test_the_windows_stop_at_the_first_nan_as_argmax_does():
    x = np.cumsum(np.random.default_rng(3).normal(size=1000))
    x[600] = np.nan
    c = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(x)))])
    assert env.largest_change_start(x, 10) == int(np.argmax(c[10:] - c[:-10])) == 590


def test_spread_percentiles_of_a_long_series_are_near_the_whole_ones():
    x = np.random.default_rng(5).normal(size=3_000_000)
    np.testing.assert_allclose(env.spread_percentiles(x), np.percentile(x, [2, 98]), atol=0.02)
    short = x[:1000]
    np.testing.assert_array_equal(env.spread_percentiles(short), np.percentile(short, [2, 98]))
