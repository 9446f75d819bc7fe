"""The one in-memory form of a log that every reader returns and every stage consumes.

Two levels:

* :class:`RawChannel` -- one channel as it was recorded: its own timestamps and
  values, already converted to internal units (seconds, degrees, degrees per
  second). Readers produce these; the simulator produces these.
* :class:`Log` -- all channels put on one grid, the gyro's own samples (one filter
  step of ``1 / sample_rate_hz`` each), by :func:`tiltlog.io.align.align_channels`:
  causally -- tilt by zero-order hold of its latest sample at or before each gyro
  sample; the encoder (a reference, not a filter input) by linear interpolation.
  Each grid sample keeps its gyro sample's own time on the source's clock
  (``Log.t_ns``). Everything downstream (sysid, filters, metrics, report) takes a
  :class:`Log`.

Internal units everywhere: ``*_s`` seconds, ``*_deg`` degrees, ``*_dps``
degrees per second, ``*_hz`` hertz. Conversions happen at the edges only (io).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Mapping

import numpy as np

__all__ = ["CHANNELS", "RawChannel", "ChannelInfo", "Gap", "TimeSource", "Log"]

#: Channels a log can hold. ``truth`` is written only by the simulator (tests).
CHANNELS = ("tilt", "gyro", "encoder", "truth")

#: Internal unit of each channel.
INTERNAL_UNITS = {"tilt": "deg", "gyro": "deg/s", "encoder": "deg", "truth": "deg", "time": "s"}


@dataclass(frozen=True, eq=False)
class RawChannel:
    """One channel as recorded, in internal units, on its own clock.

    Parameters
    ----------
    name : str
        One of :data:`CHANNELS`.
    t_s : numpy.ndarray
        Timestamps in seconds, shape (n,). The readers count them from the log's first
        timestamp, subtracted while times are still integers (ns, integer clock ticks, or the
        decimal digits of a float-seconds column; see :mod:`tiltlog.io.timecol`), so that no
        result depends on when the log was recorded. Other producers may use any origin.
    values : numpy.ndarray
        Values in internal units (deg or deg/s), shape (n,).
    source : str
        Where the channel came from, for people: ``"column 'gyro_dps'"`` or
        ``"/imu/data.angular_velocity.y"``.
    unit : str
        The unit as found in the file (before conversion), e.g. ``"rad/s"`` or
        ``"-deg/s"`` (leading ``-``: sign flipped).
    t0_ns : int or None
        When set, ``t_s`` counts from this absolute time (integer ns, e.g. since the epoch): the
        reader subtracted it in integers to keep ``t_s`` precise. None: ``t_s`` is the time itself.
    """

    name: str
    t_s: np.ndarray
    values: np.ndarray
    source: str = ""
    unit: str = ""
    t0_ns: int | None = None


@dataclass(frozen=True)
class ChannelInfo:
    """What is known about one channel of a :class:`Log`, from its own samples.

    Attributes
    ----------
    name, source, unit : str
        As in :class:`RawChannel`.
    rate_hz : float
        The channel's own sample rate: 1 / the mean of its typical steps (those within 25 % of
        the median step, so gaps and bursts do not count; see :mod:`tiltlog.io.align`).
    n_samples : int
        Number of samples the channel had in the file (after cleaning).
    held_fraction : float
        Fraction of the channel's own samples that repeat the previous value
        exactly (a sensor holding its output); for the tilt, the samples that are a hold and
        not new readings (a quantised value that did not move is a reading).
    update_rate_hz : float
        Rate at which the value actually changes (= ``rate_hz`` when nothing is held).
    jitter_s : float
        Robust spread (1.4826 * MAD) of the channel's own time steps.
    min, max : float
        Value range in internal units.
    problem : str
        Empty, or one sentence saying why the channel cannot be used and how to fix it
        (a constant channel: see :func:`tiltlog.io.sanity.channel_problem`).
    """

    name: str
    source: str
    unit: str
    rate_hz: float
    n_samples: int
    held_fraction: float = 0.0
    update_rate_hz: float = float("nan")
    jitter_s: float = 0.0
    min: float = float("nan")
    max: float = float("nan")
    problem: str = ""


#: The kinds of :class:`TimeSource`. ``header`` / ``log`` / ``publish``: a ROS or MCAP clock in integer ns.
TIME_KINDS = ("column", "header", "log", "publish", "mixed", "simulated", "")


@dataclass(frozen=True)
class TimeSource:
    """Which timestamps a log's channels are on (a fact; ``str()`` gives the sentence for people).

    Attributes
    ----------
    kind : str
        One of :data:`TIME_KINDS`: ``"column"`` (a CSV time column), ``"header"`` (``header.stamp``),
        ``"log"`` / ``"publish"`` (MCAP / bag record times), ``"mixed"`` (channels on different ones
        of those, see ``by_kind``), ``"simulated"``, or ``""`` (unknown, in-memory logs).
    column : str
        The CSV time column (kind ``"column"``).
    unit : str
        Its unit, ``s`` / ``ms`` / ``us`` / ``ns``.
    inferred_step : float or None
        When the unit was inferred from the column's median step (in the column's own numbers), that step.
    by_kind : tuple of (str, tuple of str)
        Kind ``"mixed"``: each clock kind and the channels on it, e.g. ``(("header", ("gyro",)), ("log", ("tilt",)))``.
    """

    kind: str = ""
    column: str = ""
    unit: str = ""
    inferred_step: float | None = None
    by_kind: tuple[tuple[str, tuple[str, ...]], ...] = ()

    @classmethod
    def from_kinds(cls, kinds: Mapping[str, "list[str] | tuple[str, ...]"]) -> "TimeSource":
        """From ``{kind: [channel, ...]}`` (a bag reader's per-channel clocks): one kind, or ``"mixed"``."""
        if len(kinds) == 1:
            return cls(next(iter(kinds)))
        return cls("mixed", by_kind=tuple((k, tuple(v)) for k, v in kinds.items()))

    @property
    def is_clock_ns(self) -> bool:
        """True when the times are a record / header clock in integer nanoseconds (a bag or MCAP)."""
        return self.kind in ("header", "log", "publish", "mixed")

    def __bool__(self) -> bool:
        return bool(self.kind)

    def __str__(self) -> str:
        if self.kind == "column":
            how = f", inferred from its median step {self.inferred_step:g}" if self.inferred_step is not None else ""
            return f"column {self.column!r} ({self.unit}{how})"
        if self.kind == "mixed":
            return "; ".join(f"{k} ({', '.join(v)})" for k, v in self.by_kind)
        return self.kind


@dataclass(frozen=True)
class Gap:
    """A stretch of time in which a channel had no samples (step > gap threshold)."""

    channel: str
    start_s: float
    end_s: float

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


@dataclass(frozen=True, eq=False)
class Log:
    """A log on one grid (one filter step of ``1/sample_rate_hz`` per sample), in internal units.

    Attributes
    ----------
    t_s : numpy.ndarray
        Time in seconds from the first grid sample, shape (n,): ``(t_ns - t_ns[0]) / 1e9``, the
        gyro samples' own times (jittered when their stamps are), about ``1/sample_rate_hz`` apart.
    tilt_deg : numpy.ndarray
        Tilt sensor output, zero-order held onto the grid (its latest sample at or before each
        grid time), shape (n,).
    gyro_dps : numpy.ndarray
        Gyro rate in deg/s, shape (n,).
    encoder_deg : numpy.ndarray or None
        Encoder (reference) angle in degrees, shape (n,), or None when the log has none.
    truth_deg : numpy.ndarray or None
        True angle (simulated logs only), shape (n,), or None.
    tilt_new : numpy.ndarray
        Boolean, shape (n,): True at the grid samples where a *new* tilt value
        arrived (not a held repeat). Filters fuse a tilt value once, when it is new.
    sample_rate_hz : float
        The base rate: the filters take one step of ``1/sample_rate_hz`` per grid sample.
    source : str
        The file the log was read from ("" for in-memory logs).
    time_source : TimeSource
        Which timestamps were used (``str()`` of it: ``"column 'time_ms' (ms)"``, ``"header"``, ...).
    channels : Mapping[str, ChannelInfo]
        Per-channel facts from each channel's own samples.
    gaps : tuple of Gap
        Gaps found in any channel.
    gyro_saturation_fraction : float
        Fraction of gyro samples at the clipping level.
    gyro_saturation_dps : float or None
        The clipping level (deg/s) when saturation was found.
    warnings : tuple of str
        Everything that was dropped, assumed or looks wrong, one sentence each.
    t0_ns : int or None
        The source's time of the first grid sample in integer nanoseconds (``t_ns[0]``); None for
        in-memory logs.
    t_rel_ns : numpy.ndarray of int64
        Shape (n,): ``t_s`` in exact integer ns (``t_rel_ns[0] == 0``); filled in from ``t_s`` when
        not given (in-memory logs). ``t_ns`` adds ``t0_ns`` to it.
    """

    t_s: np.ndarray
    tilt_deg: np.ndarray
    gyro_dps: np.ndarray
    encoder_deg: np.ndarray | None
    tilt_new: np.ndarray
    sample_rate_hz: float
    truth_deg: np.ndarray | None = None
    source: str = ""
    time_source: TimeSource = TimeSource()
    channels: Mapping[str, ChannelInfo] = field(default_factory=dict)
    gaps: tuple[Gap, ...] = ()
    gyro_saturation_fraction: float = 0.0
    gyro_saturation_dps: float | None = None
    warnings: tuple[str, ...] = ()
    t0_ns: int | None = None
    t_rel_ns: np.ndarray = None  # type: ignore[assignment]  # filled in by __post_init__ when not given

    def __post_init__(self) -> None:
        if self.t_rel_ns is None:
            object.__setattr__(self, "t_rel_ns", np.rint(np.asarray(self.t_s, dtype=np.float64) * 1e9)
                               .astype(np.int64))

    @property
    def t_ns(self) -> np.ndarray:
        """Each grid sample's time on the source's clock, int64 ns, shape (n,): the gyro sample's own
        stamp (an MCAP header stamp or log time, a CSV time column's value exactly), the time the
        estimate at that sample is written at. ``t0_ns + t_rel_ns`` (from 0 when ``t0_ns`` is None)."""
        return (0 if self.t0_ns is None else int(self.t0_ns)) + self.t_rel_ns

    @property
    def n_samples(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def dt_s(self) -> float:
        return 1.0 / self.sample_rate_hz

    @property
    def duration_s(self) -> float:
        return self.n_samples / self.sample_rate_hz

    @property
    def has_encoder(self) -> bool:
        return self.encoder_deg is not None

    def slice(self, start: int, stop: int | None = None) -> "Log":
        """Return the samples ``start:stop`` as a new Log (time re-based to start at 0)."""
        sl = slice(start, stop)

        def cut(a):
            return None if a is None else a[sl]

        t = self.t_s[sl]
        rel = self.t_rel_ns[sl]
        first = int(rel[0]) if rel.size else 0
        return replace(
            self,
            t0_ns=None if self.t0_ns is None else self.t0_ns + first,  # the new first sample's source time
            t_rel_ns=rel - first,
            t_s=t - (t[0] if t.size else 0.0),
            tilt_deg=self.tilt_deg[sl],
            gyro_dps=self.gyro_dps[sl],
            encoder_deg=cut(self.encoder_deg),
            truth_deg=cut(self.truth_deg),
            tilt_new=self.tilt_new[sl],
        )

    @classmethod
    def from_arrays(
        cls,
        tilt_deg: np.ndarray,
        gyro_dps: np.ndarray,
        sample_rate_hz: float,
        encoder_deg: np.ndarray | None = None,
        truth_deg: np.ndarray | None = None,
        tilt_new: np.ndarray | None = None,
    ) -> "Log":
        """Build a Log from arrays already on one uniform grid (tests, simulations).

        ``tilt_new`` defaults to "every sample whose value differs from the previous one"
        (the first sample is always new).
        """
        tilt = np.asarray(tilt_deg, dtype=float)
        n = tilt.shape[0]
        if tilt_new is None:
            tilt_new = np.ones(n, dtype=bool)
            tilt_new[1:] = tilt[1:] != tilt[:-1]
        return cls(
            t_s=np.arange(n) / float(sample_rate_hz),
            tilt_deg=tilt,
            gyro_dps=np.asarray(gyro_dps, dtype=float),
            encoder_deg=None if encoder_deg is None else np.asarray(encoder_deg, dtype=float),
            truth_deg=None if truth_deg is None else np.asarray(truth_deg, dtype=float),
            tilt_new=np.asarray(tilt_new, dtype=bool),
            sample_rate_hz=float(sample_rate_hz),
        )
