"""Parameters of the simulated rig (:class:`RigConfig`) and the true model of its tilt sensor.

Every default is documented with where it comes from: the paper (``PAPER.md``), a
vendor fact about the CMPS10 or the MLX90609, or -- stated as such -- a modelling
choice of ours where neither gives a number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from tiltlog.errors import ParamsError
from tiltlog.sysid.model import MODEL_KINDS, SensorModel

__all__ = ["PROFILES", "TILT_FILTERS", "STANDARD_GRAVITY_M_S2", "RigConfig"]

#: Motion profiles, one per experiment of the paper (Figs. 11-13, Tables II-IV).
PROFILES = ("one-direction", "swing", "fast")

#: Internal filters the simulated tilt sensor can apply (same names as :data:`tiltlog.sysid.model.MODEL_KINDS`).
TILT_FILTERS = MODEL_KINDS

#: Standard gravity in m/s^2 (ISO 80000-3).
STANDARD_GRAVITY_M_S2 = 9.80665

#: Default amplitude per profile in degrees: one-direction = height of each slow tilt,
#: swing = release angle (and the amplitude the pushes restore). ``fast`` has none.
DEFAULT_AMPLITUDE_DEG = {"one-direction": 40.0, "swing": 20.0}


#: The physical range of each field (inclusive; beyond it the simulator's arithmetic overflows, its ODE stiffens
#: into a hang, or its arrays outgrow memory): name -> (low, high, unit).
_RANGES = {
    "duration_s": (0.0, 14_400.0, " s"),
    "gyro_rate_hz": (0.0, 1e5, " Hz"), "tilt_rate_hz": (0.0, 1e5, " Hz"), "tilt_poll_rate_hz": (0.0, 1e5, " Hz"),
    "encoder_rate_hz": (0.0, 1e5, " Hz"), "truth_rate_hz": (0.0, 1e5, " Hz"), "sim_rate_hz": (0.0, 1e6, " Hz"),
    "jitter_s": (0.0, 1.0, " s"),
    "amplitude_deg": (-180.0, 180.0, " deg"), "pendulum_length_m": (0.01, 100.0, " m"),
    "pendulum_damping_per_s": (0.0, 10.0, " /s"), "push_interval_s": (0.0, 1e4, " s"),
    "tilt_delay_s": (0.0, 60.0, " s"), "tilt_window_s": (0.0, 60.0, " s"), "tilt_bandwidth_hz": (0.001, 1e4, " Hz"),
    "tilt_zeta": (0.01, 100.0, ""), "tilt_noise_deg": (0.0, 90.0, " deg"), "tilt_resolution_deg": (0.0, 90.0, " deg"),
    "tilt_range_deg": (0.0, 180.0, " deg"), "tilt_offset_deg": (-180.0, 180.0, " deg"), "lever_arm_m": (0.0, 10.0, " m"),
    "gyro_bias_dps": (-1e4, 1e4, " deg/s"), "gyro_bias_rw_dps_per_sqrt_s": (0.0, 100.0, " deg/s/sqrt(s)"),
    "gyro_noise_dps": (0.0, 1e4, " deg/s"), "gyro_bandwidth_hz": (0.01, 1e4, " Hz"),
    "gyro_range_dps": (0.0, 1e6, " deg/s"), "gyro_zero_rate_v": (-1e3, 1e3, " V"),
    "gyro_scale_v_per_dps": (1e-9, 1e3, " V/(deg/s)"), "adc_vref_v": (0.0, 1e3, " V"),
    "encoder_cpr": (1, 2**31, ""), "seed": (0, 2**63, ""),
}
#: Most internal samples a simulation may hold (``duration_s x sim_rate_hz``): 4 h at 2400 Hz is 3.5e7.
MAX_SIM_SAMPLES = 1e8


@dataclass(frozen=True)
class RigConfig:
    """Everything that defines one simulated recording of the tilt bench.

    Rates and timing
    ----------------
    profile : str
        One of :data:`PROFILES`. Default ``"swing"``.
    duration_s : float
        Length of the recording in seconds (every channel spans ``[0, duration_s)``). Default 60 s.
    seed : int
        Seed of every random draw (:class:`numpy.random.SeedSequence`, one child stream per
        component so that e.g. changing the tilt filter does not change the gyro noise).
    gyro_rate_hz : float
        Rate at which the MCU samples the gyro's analog output with its ADC. Default 100 Hz
        (an MCU-style logging loop; the paper gives no rate).
    tilt_rate_hz : float
        The tilt sensor's *internal* update rate: it samples its accelerometer, runs its
        filter and updates its output register this often; the output is held in between.
        Default 75 Hz (CMPS10 vendor fact).
    tilt_poll_rate_hz : float or None
        Rate at which the MCU reads the tilt sensor's output register over I2C. ``None``
        (default) = ``gyro_rate_hz``: read in the same loop as the gyro. When faster than
        ``tilt_rate_hz`` the log holds repeated (held) values, as a real log does.
    encoder_rate_hz : float
        Rate at which the encoder count is logged. Default 100 Hz (same MCU loop).
    truth_rate_hz : float
        Rate of the ``truth`` channel (the exact simulated angle). Default 100 Hz.
    sim_rate_hz : float
        Internal rate of the true motion and of the analog signal chain; every channel is
        sampled from it. Default 2400 Hz (a common multiple of 75 and 100 Hz, >100x the
        fastest motion).
    jitter_s : float
        Standard deviation of the sampling-time jitter of every logged channel, in seconds
        (each sample is *taken* at its jittered time and stamped with it, like an MCU loop
        with an irregular period; clipped to +-0.45 of a period so time never goes back).
        Default 0.

    Motion
    ------
    amplitude_deg : float or None
        ``one-direction``: height of each slow tilt (each one 80-100 % of it); ``swing``: the
        release angle, and the amplitude the pushes restore (85-100 % of it). ``None`` = the
        profile's default (40 deg, 20 deg); must be ``None`` for ``fast``.
    pendulum_length_m : float
        Equivalent length L of the pendulum, theta'' = -(g/L) sin(theta) - c theta' + pushes.
        Default 1.0 m (small-amplitude period 2.0 s; the paper gives no dimension).
    pendulum_damping_per_s : float
        Viscous damping c in 1/s (amplitude decays as exp(-c t / 2)). Default 0.1 /s (the
        swing loses about 40 % of its amplitude in 10 s between pushes; modelling choice).
    push_interval_s : float
        Mean time between the pushes that re-excite the swing (each interval 70-130 % of it;
        a push is a 0.2 s half-sine torque given as the pendulum passes the bottom, sized to
        restore the amplitude). 0 = never push. Default 10 s.

    Tilt sensor (CMPS10-like)
    -------------------------
    tilt_delay_s : float
        Constant pure output delay: a value computed from the accelerometer sample at time t
        becomes readable at t + tilt_delay_s. Default 0.2 s -- a modelling choice: the paper
        measures a constant delay but PAPER.md gives no figure; with the 0.6 s buffer it
        makes the low-frequency group delay 0.5 s, which at the ~20 deg/s of the slow
        one-direction test gives an error of the size of Table II's (~10 deg max).
    tilt_filter : str
        The sensor's internal filter, one of :data:`TILT_FILTERS`. Default
        ``"moving_average"`` (CMPS10: its output is filtered by a sample buffer).
    tilt_window_s : float
        Moving-average window: ``round(tilt_window_s * tilt_rate_hz)`` internal samples.
        Default 0.6 s (CMPS10 vendor fact: a 45-sample buffer at 75 Hz).
    tilt_bandwidth_hz : float
        -3 dB bandwidth of the ``first_order`` / ``second_order`` filters. Default 0.16 Hz
        (the tilt sensor's bandwidth as the paper reports it).
    tilt_zeta : float
        Damping ratio of the ``second_order`` filter. Default 0.7 (modelling choice; with
        0.7071 the -3 dB frequency equals the natural frequency).
    tilt_noise_deg : float
        Std of the white noise on each new output value, in degrees. Default 0.1 deg
        (modelling choice, the size of the output resolution).
    tilt_resolution_deg : float
        Output quantisation step. Default 0.1 deg (CMPS10 fact; 1.0 gives its whole-degree
        registers). 0 = no quantisation.
    tilt_range_deg : float
        Output clipped to +-this. Default 85 deg (CMPS10 fact).
    tilt_offset_deg : float
        Constant calibration offset of the output. Default 0 (the CMPS10's ~1 deg accuracy
        would allow up to ~1).
    lever_arm_m : float
        Distance of the sensor's accelerometer from the pivot. The accelerometer sees gravity
        plus the tangential (r theta'') and centripetal (r theta'^2) acceleration of its
        point, and the sensor's tilt is atan2 of those components, so motion corrupts it.
        Default 0.05 m (board mounted near the pivot; the paper gives no dimension).

    Gyroscope (MLX90609-like, analog, read by the MCU's ADC)
    -------------------------------------------------------
    gyro_bias_dps : float
        Constant part of the bias b_b (eq. 11-14), in deg/s. Default 0.5 deg/s (modelling
        choice: a zero-rate output a few ADC steps off its nominal value).
    gyro_bias_rw_dps_per_sqrt_s : float
        Rate random walk of the bias b_R (db_R/dt = w2, eq. 14): std of b_R grows as this
        times sqrt(t). Default 0.005 deg/s/sqrt(s) (modelling choice).
    gyro_noise_dps : float
        RMS of the gyro's white rate noise as seen at its output (after its low-pass),
        before the ADC. Default 0.15 deg/s (~0.03 deg/s/sqrt(Hz) over the 16 Hz band;
        modelling choice of the order of the MLX90609's noise).
    gyro_bandwidth_hz : float
        First-order low-pass of the gyro's output. Default 16 Hz (MLX90609, PAPER.md).
    gyro_range_dps : float
        The analog output saturates at +-this. Default 75 deg/s (MLX90609, PAPER.md).
    gyro_adc_bits : int
        Resolution of the MCU's ADC. Default 10 (PAPER.md).
    gyro_zero_rate_v : float
        V_omega=0 of eq. 2: output voltage at zero rate. Default 2.5 V (MLX90609 datasheet,
        5 V supply; not in PAPER.md).
    gyro_scale_v_per_dps : float
        Scale factor of eq. 2 in V per deg/s. Default 0.02667 V/(deg/s) (MLX90609 +-75 deg/s
        version: +-75 deg/s spans 0.5-4.5 V; datasheet, not in PAPER.md).
    adc_vref_v : float
        ADC reference voltage: code = round(V / Vref * 2**bits). Default 5.0 V. With the
        defaults one ADC step is 5 / 1024 / 0.02667 = 0.183 deg/s.

    Encoder
    -------
    encoder_cpr : int
        Counts per revolution after quadrature decoding; the encoder reads
        round(theta * cpr / 360) * 360 / cpr. Default 4000 (a 1000-line encoder x4:
        0.09 deg, the paper's "< 0.1 deg").
    """

    profile: str = "swing"
    duration_s: float = 60.0
    seed: int = 0
    # rates and timing
    gyro_rate_hz: float = 100.0
    tilt_rate_hz: float = 75.0
    tilt_poll_rate_hz: float | None = None
    encoder_rate_hz: float = 100.0
    truth_rate_hz: float = 100.0
    sim_rate_hz: float = 2400.0
    jitter_s: float = 0.0
    # motion
    amplitude_deg: float | None = None
    pendulum_length_m: float = 1.0
    pendulum_damping_per_s: float = 0.1
    push_interval_s: float = 10.0
    # tilt sensor
    tilt_delay_s: float = 0.2
    tilt_filter: str = "moving_average"
    tilt_window_s: float = 0.6
    tilt_bandwidth_hz: float = 0.16
    tilt_zeta: float = 0.7
    tilt_noise_deg: float = 0.1
    tilt_resolution_deg: float = 0.1
    tilt_range_deg: float = 85.0
    tilt_offset_deg: float = 0.0
    lever_arm_m: float = 0.05
    # gyro
    gyro_bias_dps: float = 0.5
    gyro_bias_rw_dps_per_sqrt_s: float = 0.005
    gyro_noise_dps: float = 0.15
    gyro_bandwidth_hz: float = 16.0
    gyro_range_dps: float = 75.0
    gyro_adc_bits: int = 10
    gyro_zero_rate_v: float = 2.5
    gyro_scale_v_per_dps: float = 0.02667
    adc_vref_v: float = 5.0
    # encoder
    encoder_cpr: int = 4000

    def __post_init__(self) -> None:
        for f in fields(self):  # -0.0 is 0 (numpy's random draws refuse a scale of -0.0)
            v = getattr(self, f.name)
            if isinstance(v, float) and v == 0.0:
                object.__setattr__(self, f.name, 0.0)
        self._validate()

    # ------------------------------------------------------------------ validation
    def _validate(self) -> None:
        if self.profile not in PROFILES:
            raise ParamsError(f"unknown profile {self.profile!r}; expected one of {', '.join(PROFILES)}")
        if self.tilt_filter not in TILT_FILTERS:
            raise ParamsError(
                f"unknown tilt filter {self.tilt_filter!r}; expected one of {', '.join(TILT_FILTERS)}"
            )
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("profile", "tilt_filter") or v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParamsError(f"{f.name} must be a finite number, got {v!r}")
        positive = (
            "duration_s", "gyro_rate_hz", "tilt_rate_hz", "encoder_rate_hz", "truth_rate_hz",
            "sim_rate_hz", "pendulum_length_m", "tilt_window_s", "tilt_bandwidth_hz", "tilt_zeta",
            "tilt_range_deg", "gyro_bandwidth_hz", "gyro_range_dps", "gyro_scale_v_per_dps",
            "adc_vref_v",
        )
        for name in positive:
            if getattr(self, name) <= 0:
                raise ParamsError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.tilt_poll_rate_hz is not None and self.tilt_poll_rate_hz <= 0:
            raise ParamsError(f"tilt_poll_rate_hz must be > 0, got {self.tilt_poll_rate_hz!r}")
        non_negative = (
            "jitter_s", "pendulum_damping_per_s", "push_interval_s", "tilt_delay_s", "tilt_noise_deg",
            "tilt_resolution_deg", "lever_arm_m", "gyro_bias_rw_dps_per_sqrt_s", "gyro_noise_dps",
        )
        for name in non_negative:
            if getattr(self, name) < 0:
                raise ParamsError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("gyro_adc_bits", "encoder_cpr", "seed"):
            v = getattr(self, name)
            if int(v) != v or v < (0 if name == "seed" else 1):
                raise ParamsError(f"{name} must be a {'non-negative' if name == 'seed' else 'positive'} integer, got {v!r}")
        if not 1 <= self.gyro_adc_bits <= 24:
            raise ParamsError(f"gyro_adc_bits must be between 1 and 24, got {self.gyro_adc_bits!r}")
        fastest = max(self.gyro_rate_hz, self.tilt_rate_hz, self.poll_rate_hz, self.encoder_rate_hz, self.truth_rate_hz)
        if self.sim_rate_hz < 4 * fastest:
            raise ParamsError(
                f"sim_rate_hz ({self.sim_rate_hz:g}) must be at least 4x the fastest channel rate ({fastest:g} Hz)"
            )
        if self.sim_rate_hz < 20 * self.gyro_bandwidth_hz:
            raise ParamsError(
                f"sim_rate_hz ({self.sim_rate_hz:g}) must be at least 20x gyro_bandwidth_hz ({self.gyro_bandwidth_hz:g})"
            )
        if self.tilt_filter == "moving_average" and self.window_samples < 1:
            raise ParamsError(
                f"tilt_window_s ({self.tilt_window_s:g}) is shorter than one internal update "
                f"(1/{self.tilt_rate_hz:g} s)"
            )
        if self.tilt_filter in ("first_order", "second_order") and self.tilt_bandwidth_hz >= self.tilt_rate_hz / 2:
            raise ParamsError(
                f"tilt_bandwidth_hz ({self.tilt_bandwidth_hz:g}) must be below half the internal update rate "
                f"({self.tilt_rate_hz / 2:g} Hz)"
            )
        if self.profile == "fast" and self.amplitude_deg is not None:
            raise ParamsError("amplitude_deg does not apply to the 'fast' profile (its motion is set by rates)")
        if self.amplitude_deg is not None and not 0 < self.amplitude_deg < 90:
            raise ParamsError(f"amplitude_deg must be in (0, 90), got {self.amplitude_deg!r}")
        for name, (lo, hi, unit) in _RANGES.items():
            v = getattr(self, name)
            if v is not None and not lo <= v <= hi:
                raise ParamsError(f"{name} must be {lo:g} to {hi:g}{unit}, got {v!r} (a rig the simulator models)")
        if self.duration_s * self.sim_rate_hz > MAX_SIM_SAMPLES:
            raise ParamsError(f"duration_s x sim_rate_hz = {self.duration_s * self.sim_rate_hz:.3g} internal samples; "
                              f"at most {MAX_SIM_SAMPLES:.0e} (shorten the run or lower sim_rate_hz)")
        jitter_limit = 0.45 / fastest
        if self.jitter_s > jitter_limit:
            raise ParamsError(f"jitter_s ({self.jitter_s:g}) must be below 0.45 of the fastest period ({jitter_limit:g} s)")

    # ------------------------------------------------------------------ derived figures
    @property
    def poll_rate_hz(self) -> float:
        """Rate at which the tilt output is read (``tilt_poll_rate_hz`` or ``gyro_rate_hz``)."""
        return float(self.gyro_rate_hz if self.tilt_poll_rate_hz is None else self.tilt_poll_rate_hz)

    @property
    def amplitude(self) -> float:
        """The amplitude in degrees that applies to this profile (NaN for ``fast``)."""
        if self.amplitude_deg is not None:
            return float(self.amplitude_deg)
        return DEFAULT_AMPLITUDE_DEG.get(self.profile, float("nan"))

    @property
    def window_samples(self) -> int:
        """Moving-average length in internal updates: ``round(tilt_window_s * tilt_rate_hz)``."""
        return int(round(self.tilt_window_s * self.tilt_rate_hz))

    @property
    def tilt_f0_hz(self) -> float:
        """Natural frequency of the ``second_order`` filter whose -3 dB point is ``tilt_bandwidth_hz``."""
        z2 = self.tilt_zeta**2
        return float(self.tilt_bandwidth_hz / math.sqrt(1 - 2 * z2 + math.sqrt((1 - 2 * z2) ** 2 + 1)))

    @property
    def gyro_lsb_dps(self) -> float:
        """One ADC step in deg/s through eq. 2: ``Vref / 2**bits / scale``."""
        return float(self.adc_vref_v / 2**self.gyro_adc_bits / self.gyro_scale_v_per_dps)

    @property
    def encoder_step_deg(self) -> float:
        """One encoder count in degrees."""
        return 360.0 / self.encoder_cpr

    def sensor_model(self) -> SensorModel:
        """The true lag-plus-delay model of the simulated tilt sensor (what sysid should find).

        The sensor samples its accelerometer every ``T = 1/tilt_rate_hz``, filters the samples
        digitally, and its output becomes readable ``tilt_delay_s`` later, held until the next
        update (zero-order hold). In terms of :class:`~tiltlog.sysid.model.SensorModel`:

        * ``moving_average``: a mean of ``N = round(tilt_window_s * tilt_rate_hz)`` samples has a
          group delay of (N-1)T/2; the hold adds T/2 on average; together exactly the N T / 2 of a
          continuous boxcar of width ``window_s = N T``. So ``window_s = N T`` and
          ``delay_s = tilt_delay_s``.
        * ``first_order`` / ``second_order``: the filters are the bilinear (Tustin) discretisation of
          the continuous ones, which keeps their low-frequency group delay (tau, zeta/(pi f0)); the
          hold adds T/2, so ``delay_s = tilt_delay_s + T/2``.
        * ``none``: ``delay_s = tilt_delay_s + T/2``.

        The accelerometer at ``lever_arm_m`` sees the tangential acceleration: for small angles the
        tilt is ``theta + (r / g) theta''``, so ``accel_s2 = lever_arm_m / g``.

        Not in the model (small or not linear): the hold's extra magnitude roll-off
        ``|sinc(f T)|`` (< 0.1 % below 1 Hz at 75 Hz), aliasing of the 75 Hz sampling, the
        centripetal term and large-angle nonlinearity of the accelerometer tilt, noise, quantisation, the +-85 deg
        clip and the offset. Sampling the held output at ``poll_rate_hz`` adds no delay of its own
        (a poll reads the value valid at its time stamp), but the T/2 of the hold is a mean over
        poll phases: with commensurate clocks (75 Hz updates read at 100 Hz) a poll sees only four
        phases of the update cycle, so one recording's mean hold delay is T/2 +- T/8
        (+-1.7 ms), depending on the random phase between the two clocks.
        """
        t_update = 1.0 / self.tilt_rate_hz
        kind = self.tilt_filter
        accel = self.lever_arm_m / STANDARD_GRAVITY_M_S2  # tilt ~ theta + (r / g) theta'' (small angles)
        if kind == "moving_average":
            return SensorModel(kind, delay_s=self.tilt_delay_s, window_s=self.window_samples / self.tilt_rate_hz,
                               accel_s2=accel)
        delay = self.tilt_delay_s + t_update / 2
        if kind == "first_order":
            return SensorModel(kind, delay_s=delay, tau_s=1.0 / (2 * math.pi * self.tilt_bandwidth_hz), accel_s2=accel)
        if kind == "second_order":
            return SensorModel(kind, delay_s=delay, f0_hz=self.tilt_f0_hz, zeta=self.tilt_zeta, accel_s2=accel)
        return SensorModel("none", delay_s=delay, accel_s2=accel)
