"""Every default of the filters and the evaluation, in one place (light to import: the CLI's help reads it).

:class:`~tiltlog.filters.base.FilterParams`'s field defaults, :func:`~tiltlog.filters.default_params`
(the first-run parameters at a log's rate), the evaluation window and the CLI's help text read these.
"""

from __future__ import annotations

import math

__all__ = ["BETA_RAD_S", "A1_DEG2", "A2_DEG2", "Q_ANGLE_DEG2", "Q_BIAS_DPS2", "DELAY_SAMPLES", "P0_BIAS_DPS2",
           "GYRO_LAG_S", "GYRO_RANGE_DPS", "GYRO_SCALE", "GYRO_NOISE_DENSITY_DPS_RTHZ",
           "GYRO_RATE_RANDOM_WALK_DPS_RTS", "DEFAULT_SKIP_S"]

#: Complementary-filter crossover, rad/s (the paper's).
BETA_RAD_S = 1.0
#: Tilt measurement variance at update instants, deg^2 (CMPS10: ~1 deg accuracy, a fraction of a degree of scatter).
A1_DEG2 = 0.5
#: mkf measurement variance between updates, deg^2 (inf: M = F^(N-1), eq. 33).
A2_DEG2 = math.inf
#: Process-noise variance of the angle per sample, deg^2, when no rate is known (``FilterParams()``).
Q_ANGLE_DEG2 = 1e-5
#: Process-noise variance of the bias per sample, (deg/s)^2, when no rate is known.
Q_BIAS_DPS2 = 1e-7
#: Delay compensated by the delay-only filters, samples, when nothing is identified.
DELAY_SAMPLES = 0
#: Initial bias variance, (deg/s)^2.
P0_BIAS_DPS2 = 1.0
#: Gyro lag compensated, s (0: none).
GYRO_LAG_S = 0.0
#: Gyro clipping level, deg/s (inf: no rebuild).
GYRO_RANGE_DPS = math.inf
#: What the gyro rate is divided by (1: as logged).
GYRO_SCALE = 1.0
#: Gyro white noise density used for the default ``q_angle``, deg/s/sqrt(Hz)
#: (the MLX90609's data-sheet figure, 0.03 deg/s/sqrt(Hz)).
GYRO_NOISE_DENSITY_DPS_RTHZ = 0.03
#: Gyro rate random walk used for the default ``q_bias``, deg/s/sqrt(s).
GYRO_RATE_RANDOM_WALK_DPS_RTS = 0.003
#: Seconds at the start of a log left out of every error metric (the filters' warm-up).
DEFAULT_SKIP_S = 2.0
