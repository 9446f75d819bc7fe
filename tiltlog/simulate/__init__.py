"""The rig simulator behind ``sample_logs/`` and the tests: the paper's bench, sensor by sensor.

>>> rec = simulate(RigConfig(profile="swing", duration_s=10.0, seed=1))
>>> sorted(rec.channels)
['encoder', 'gyro', 'tilt', 'truth']

A :class:`Recording` holds each channel as a :class:`~tiltlog.log.RawChannel` on its own clock,
as a real recording would: the gyro sampled by the MCU's ADC at ``gyro_rate_hz``, the tilt
sensor's held output read at ``poll_rate_hz`` (new values at ``tilt_rate_hz`` only), the encoder
at ``encoder_rate_hz`` and the true angle at ``truth_rate_hz``. See :class:`RigConfig` for every
physical choice and its source, and :meth:`RigConfig.sensor_model` for the tilt sensor's true
lag and delay.

Modules: :mod:`.config` (parameters), :mod:`.profiles` (true motion), :mod:`.sensors` (sensors).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tiltlog.log import Log, RawChannel
from tiltlog.simulate.config import PROFILES, TILT_FILTERS, RigConfig

if TYPE_CHECKING:  # the physics modules pull in scipy; import them when simulating, not on `import tiltlog.cli`
    from tiltlog.simulate.profiles import Motion

__all__ = ["PROFILES", "TILT_FILTERS", "RigConfig", "Recording", "simulate", "simulate_motion"]

#: Order of the child random streams spawned from the seed (do not reorder: it changes every log).
_STREAMS = ("motion", "tilt", "gyro", "clock_tilt", "clock_gyro", "clock_encoder", "clock_truth")


@dataclass(frozen=True, eq=False)
class Recording:
    """One simulated recording.

    Attributes
    ----------
    config : RigConfig
        What was simulated.
    channels : dict of str to RawChannel
        ``'tilt'``, ``'gyro'``, ``'encoder'``, ``'truth'``, each on its own timestamps (seconds
        from the start of the recording) in internal units (deg, deg/s).
    gyro_bias : RawChannel or None
        The true gyro bias b (deg/s) at the gyro's timestamps (eq. 1: reading = omega + b);
        not a recorded channel, for tests of bias estimation.
    motion : Motion or None
        The true motion on the simulator's fine grid (pre-roll included).
    """

    config: RigConfig
    channels: dict[str, RawChannel]
    gyro_bias: RawChannel | None = None
    motion: Motion | None = None

    def sensor_model(self):
        """The tilt sensor's true lag-plus-delay model (:meth:`RigConfig.sensor_model`)."""
        return self.config.sensor_model()

    def to_log(self, rate_hz: float | None = None) -> Log:
        """Put the channels on one clock with :func:`tiltlog.io.align.align_channels`.

        ``rate_hz`` = None: the base rate is the gyro's.
        """
        from tiltlog.io.align import align_channels
        from tiltlog.log import TimeSource

        return align_channels(
            self.channels,
            rate_hz=rate_hz,
            source=f"simulate:{self.config.profile}",
            time_source=TimeSource("simulated"),
        )

    def write(self, path: str | Path, fmt: str) -> None:
        """Write the channels with :func:`tiltlog.io.writers.write_channels`.

        ``fmt``: ``'csv'``, ``'mcap'`` (JSON messages) or ``'ros2'`` (ROS 2 CDR: Imu, JointState
        and Float64 topics at their own rates).
        """
        from tiltlog.io.writers import write_channels

        write_channels(path, self.channels, fmt)


def simulate_motion(config: RigConfig) -> Motion:
    """The true motion of ``config`` on the fine grid, as :func:`simulate` uses it."""
    from tiltlog.simulate.profiles import make_motion, time_grid

    rngs = _rngs(config.seed)
    return make_motion(config, time_grid(config, _preroll_s(config)), rngs["motion"])


def simulate(config: RigConfig) -> Recording:
    """Simulate one recording of the bench described by ``config`` (deterministic for a seed)."""
    from tiltlog.simulate import sensors
    from tiltlog.simulate.profiles import make_motion, time_grid

    rngs = _rngs(config.seed)
    motion = make_motion(config, time_grid(config, _preroll_s(config)), rngs["motion"])
    d, j = config.duration_s, config.jitter_s

    t_tilt = sensors.sample_times(config.poll_rate_hz, d, j, rngs["clock_tilt"])
    t_gyro = sensors.sample_times(config.gyro_rate_hz, d, j, rngs["clock_gyro"])
    t_enc = sensors.sample_times(config.encoder_rate_hz, d, j, rngs["clock_encoder"])
    t_truth = sensors.sample_times(config.truth_rate_hz, d, j, rngs["clock_truth"])

    tilt = sensors.tilt_sensor(config, motion, t_tilt, rngs["tilt"]).polled_deg
    gyro, bias = sensors.gyro(config, motion, t_gyro, rngs["gyro"])
    enc = sensors.encoder(config, motion, t_enc)
    truth = np.interp(t_truth, motion.t_s, motion.theta_deg)

    channels = {
        "tilt": RawChannel("tilt", t_tilt, tilt, source="simulated CMPS10-like tilt sensor", unit="deg"),
        "gyro": RawChannel("gyro", t_gyro, gyro, source="simulated MLX90609-like gyro via 10-bit ADC", unit="deg/s"),
        "encoder": RawChannel("encoder", t_enc, enc, source=f"simulated encoder, {config.encoder_cpr} counts/rev", unit="deg"),
        "truth": RawChannel("truth", t_truth, truth, source="simulated true angle", unit="deg"),
    }
    bias_ch = RawChannel("gyro_bias", t_gyro, bias, source="simulated true gyro bias", unit="deg/s")
    return Recording(config=config, channels=channels, gyro_bias=bias_ch, motion=motion)


def _rngs(seed: int) -> dict[str, np.random.Generator]:
    children = np.random.SeedSequence(int(seed)).spawn(len(_STREAMS))
    return {name: np.random.default_rng(child) for name, child in zip(_STREAMS, children)}


def _preroll_s(config: RigConfig) -> float:
    """Rest before t = 0: 10 s, or longer when the tilt filter and delay need more to settle.

    A fixed length (for all but very slow filters) keeps the fine grid, and so every random
    stream, the same when only the tilt sensor's parameters change.
    """
    model = config.sensor_model()
    if model.kind == "first_order":
        settle = 8 * model.tau_s
    elif model.kind == "second_order":
        settle = 8 / (2 * np.pi * model.f0_hz * min(model.zeta, 1.0))
    elif model.kind == "moving_average":
        settle = model.window_s
    else:
        settle = 0.0
    return float(max(10.0, config.tilt_delay_s + settle + 2.0 / config.tilt_rate_hz + 1.0))
