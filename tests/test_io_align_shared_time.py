"""Channels sharing one time array (one CSV time column) are aligned exactly as with their own copies:
the per-time-column memo of :func:`tiltlog.io.align.align_channels` changes no fact, gap, flag or value."""

import numpy as np

from tiltlog.io.align import align_channels
from tiltlog.log import RawChannel


def _raw(shared: bool, jitter: bool):
    rng = np.random.default_rng(5)
    n = 5000
    t = np.arange(n) / 100.0
    if jitter:
        t = t + rng.uniform(-2e-4, 2e-4, n)
        t = np.delete(t, np.arange(2000, 2010))               # a 0.1 s gap in every channel
    m = t.size
    tilt = np.round(np.repeat(rng.normal(size=m // 3 + 1), 3)[:m], 1)   # held over 3 samples
    vals = {"tilt": tilt, "gyro": rng.normal(size=m), "encoder": np.cumsum(rng.normal(size=m))}
    return {c: RawChannel(c, t if shared else t.copy(), v) for c, v in vals.items()}


def test_shared_time_column_gives_the_same_log():
    for jitter in (False, True):
        a, b = align_channels(_raw(True, jitter)), align_channels(_raw(False, jitter))
        assert a.channels == b.channels and a.gaps == b.gaps and a.warnings == b.warnings
        assert bool(a.gaps) == jitter
        for f in ("t_s", "tilt_deg", "gyro_dps", "encoder_deg", "tilt_new"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
        assert not a.tilt_new.all()
