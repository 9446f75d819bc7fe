"""Put raw channels, each on its own clock, onto one grid: the gyro's own samples, causally (a :class:`Log`).

Rules
-----
* **Own rate** of a channel: 1 / the mean of its typical steps (those within 25 % of
  the median step: gaps and bursts excluded). For regular sampling this is
  1 / median step; it stays exact when timestamps are quantised (epoch seconds
  as float64 have a 0.24 us resolution) or jittered.
* **Grid: the gyro's own samples.** Every grid sample is a gyro sample, at its own
  timestamp (``Log.t_ns``: the source's clock, integer ns), over the time span where tilt,
  gyro and (if present) encoder all have data; ``t_s`` counts from the first. The filters take
  one step of ``1 / sample_rate_hz`` per grid sample, as the firmware's loop takes one per gyro
  reading. ``sample_rate_hz`` is the gyro's own rate, or ``rate_hz`` when that is within
  :data:`OWN_RATE_TOLERANCE` of it (the loop's nominal rate, e.g. 100 Hz for a ``millis()``
  clock measured at 100.001 Hz). A rate within 1 ppm of an integer is snapped to it.
  Within a gyro gap (a step longer than ``gap_steps`` of its median steps) the gyro is held at
  its median step, so the filter's time keeps up with the clock's; those grid samples carry
  the times the missing readings would have had.
* **Causal.** No grid sample uses an input sample stamped after it: the **tilt** is a
  zero-order hold of its latest sample at or before the grid sample's time (a sensor holds its
  output), and so is the gyro inside a gap. The **encoder** and **truth** -- the references an
  estimate is judged against, never filter inputs -- are linearly interpolated
  (``numpy.interp``) onto the grid's times.
* **Resampled grid** (``rate_hz`` further than :data:`OWN_RATE_TOLERANCE` from the gyro's
  rate): a uniform grid at ``rate_hz`` from the start of the span, tilt *and gyro* held (latest
  sample at or before each grid time), encoder and truth interpolated; ``t_ns`` are the grid's
  times on the source's clock (not any sample's own stamp).
* **tilt_new**: True at the grid samples where a new tilt value arrived. On the
  tilt channel's own samples a value that differs from the previous one is new. A
  value equal to the previous one is a held repeat, *unless* the value has stayed
  the same for longer than the channel's typical update period -- then it is a
  genuine new reading that happens to be equal (a pendulum at rest, a quantised
  sensor). The update period ``T_u`` comes from the densest ~1 s window of value
  changes (a held value cannot change without an update, so no window has more
  changes than updates, and while the rig moves every update changes the value);
  ``T_max`` is ``T_u`` rounded up to whole own steps. A
  channel with ``T_u`` <= 1.1 own steps updates at its own rate and every sample
  is new, and so is every sample of a channel whose changes come on runs of consecutive samples
  longer than a hold of ``T_u`` allows (a quantised value read at every sample: its repeats are the
  value not moving, see :func:`_quantised_not_held`); otherwise, within a run of equal values, samples at ``T_max``,
  ``T_max + T_u``, ``T_max + 2 T_u``... after the last change are new (so a rest
  keeps the sensor's rhythm, never flagging a sample before its real update could
  have come). A grid sample is new when any new tilt sample arrived since the
  previous grid sample.
* **Cleaning** (each with a warning): non-finite samples dropped; duplicate
  timestamps (later sample dropped) and a few isolated backward samples dropped
  (see :mod:`tiltlog.io.clean`); gaps (> ``gap_steps`` x the channel's median
  step) reported; gyro saturation (see :func:`gyro_saturation`) reported.
* **Too short**: fewer than :data:`MIN_SAMPLES` grid samples or less than
  :data:`MIN_DURATION_S` -> :class:`~tiltlog.errors.LogTooShort`.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from tiltlog.errors import ChannelNotFound, LogFormatError, LogTooShort
from tiltlog.io.clean import monotonic_keep
from tiltlog.io.memory import check_grid_fits
from tiltlog.io.sanity import absurd_mask, channel_problem
from tiltlog.log import ChannelInfo, Gap, Log, RawChannel, TimeSource

__all__ = ["align_channels", "gyro_saturation", "new_samples", "MIN_SAMPLES", "MIN_DURATION_S", "OWN_RATE_TOLERANCE"]

MIN_SAMPLES = 50
MIN_DURATION_S = 2.0
REQUIRED = ("tilt", "gyro")
#: Minimum level (deg/s) a plateau must reach to count as gyro saturation.
MIN_SATURATION_DPS = 10.0
#: A ``rate_hz`` within this fraction of the gyro's own rate keeps the grid on the gyro's samples
#: (it names the loop's nominal rate); further away, the grid is resampled at ``rate_hz`` by holding.
OWN_RATE_TOLERANCE = 0.01


def _rate_from_step(step_s: float) -> float:
    rate = 1.0 / step_s
    near = round(rate)
    return float(near) if near > 0 and abs(rate - near) <= 1e-6 * rate else rate


def new_samples(t_s: np.ndarray, values: np.ndarray, own_step_s: float | None = None) -> tuple[np.ndarray, float]:
    """Which of a channel's own samples are new readings (not held repeats).

    Parameters
    ----------
    t_s : numpy.ndarray
        Strictly increasing timestamps in seconds, shape (n,).
    values : numpy.ndarray
        Shape (n,).
    own_step_s : float, optional
        The channel's median step, if already known.

    Returns
    -------
    new : numpy.ndarray of bool
        Shape (n,); the first sample is always new.
    update_period_s : float
        The typical update period ``T_u`` (see the module docstring).
    """
    n = t_s.shape[0]
    changed = np.ones(n, dtype=bool)
    np.not_equal(values[1:], values[:-1], out=changed[1:])
    if own_step_s is None:
        own_step_s = float(np.median(np.diff(t_s))) if n > 1 else 1.0
    if changed.all():
        return changed, own_step_s
    period, longest = _update_period(t_s, changed, own_step_s)
    if period <= 1.1 * own_step_s or _quantised_not_held(changed, period / own_step_s):
        # the channel updates at its own rate (its repeats are a quantised value that did not move): every
        # sample is a reading
        return np.ones(n, dtype=bool), own_step_s
    # k = where(since >= longest, floor((since - longest) / period + 1e-9) + 1, 0): the updates since the
    # last change; computed in place (each temporary of the log's length is fresh memory to fault in)
    run = np.cumsum(changed)
    run -= 1
    k = np.take(t_s[changed], run)
    del run
    np.subtract(t_s, k, out=k)                             # since the last change, s
    early = k < longest - 1e-9 * longest
    k -= longest
    k /= period
    k += 1e-9
    np.floor(k, out=k)
    k += 1
    k[early] = 0
    new = changed.copy()
    new[1:] |= k[1:] != k[:-1]
    return new, period


#: Stretches of changes on consecutive samples longer than a hold allows, needed to call the repeats quantisation.
_MIN_LONG_RUNS = 3


def _quantised_not_held(changed: np.ndarray, period_steps: float) -> bool:
    """True when the pattern of value changes rules out a hold of ``period_steps`` own steps.

    A sensor that updates every ``p > 1`` steps cannot change its value on more than
    ``1 / (p - 1) + 1`` consecutive samples (between two updates one sample at least repeats);
    a quantised value read at every sample changes on long runs of consecutive samples while the
    rig moves fast, and repeats where it moves slowly -- the repeats of a tilt quantised to whole
    degrees at 100 Hz, not a 62 Hz sensor. Long runs in several places say so.
    """
    if period_steps <= 1.0 or changed.size < 8:
        return False
    allowed = 1.0 / (period_steps - 1.0) + 2.0
    starts, lengths = _runs(changed[1:])
    return int(np.count_nonzero(lengths > allowed)) >= _MIN_LONG_RUNS


#: ``--rate`` this many times away from every checked channel's own rate is said.
_FAR_RATE = 2.0


def _far_rate(rate: float, infos: Mapping[str, ChannelInfo]) -> list[str]:
    """The warning for a ``--rate`` more than :data:`_FAR_RATE` times away from the channels' own rates."""
    own = {c: infos[c].rate_hz for c in ("tilt", "gyro", "encoder") if c in infos and infos[c].rate_hz > 0}
    if not own:
        return []
    hi, lo = max(own.values()), min(own.values())
    if rate * _FAR_RATE < lo:
        return [f"--rate {rate:g} Hz is {lo / rate:.3g}x below the channels' own rates ({_rates(own)}): they are "
                f"resampled onto it (every input held), and what moves faster than "
                f"{rate / 2:g} Hz is lost"]
    if rate > _FAR_RATE * hi:
        return [f"--rate {rate:g} Hz is {rate / hi:.3g}x above the channels' own rates ({_rates(own)}): the grid "
                f"only repeats their samples"]
    return []


def _rates(own: Mapping[str, float]) -> str:
    return ", ".join(f"{c} {r:.4g} Hz" for c, r in own.items())


def _update_period(t_s: np.ndarray, changed: np.ndarray, own_step_s: float) -> tuple[float, float]:
    """The sensor's update period ``T_u`` and the longest gap ``T_max`` one update can leave.

    A held value cannot change without an update, so the number of value changes in any
    stretch of time is at most the number of updates: the densest ~1 s window of changes
    (while the rig moves, every update changes the value) gives the update rate. ``T_max``
    is ``T_u`` rounded up to whole own steps (75 Hz updates read at 100 Hz leave gaps of
    one or two polls). Both are at least one own step.
    """
    n = t_s.size
    w = int(max(20, round(1.0 / own_step_s)))
    if n < w:
        span = float(t_s[-1] - t_s[0]) + own_step_s if n > 1 else own_step_s
        rate = max(int(changed.sum()), 1) / span
    else:
        m = n // w
        counts = changed[: m * w].reshape(m, w).sum(axis=1)
        if m > 1:  # the same windows shifted by half, so a burst of motion is not split
            h = w // 2
            m2 = (n - h) // w
            counts = np.concatenate([counts, changed[h : h + m2 * w].reshape(m2, w).sum(axis=1)])
        rate = max(int(counts.max()), 1) / (w * own_step_s)
    period = max(1.0 / rate, own_step_s)
    longest = max(np.ceil(period / own_step_s - 1e-6) * own_step_s, own_step_s)
    return float(period), float(longest)


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start indices and lengths of the runs of True in ``mask``."""
    padded = np.concatenate(([False], mask, [False])).astype(np.int8)
    d = np.diff(padded)
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return starts, stops - starts


def gyro_saturation(values_dps: np.ndarray, min_run: int = 3, rate_hz: float | None = None) -> tuple[float, float | None]:
    """Detect clipping of a gyro: plateaus at its extreme values.

    For each sign, the samples equal (to 1e-9 relative) to the extreme value are
    found; they count as saturated when they come in runs of at least ``min_run``
    consecutive samples, the extreme is at least :data:`MIN_SATURATION_DPS`, and
    there are at least two such runs or one of at least 10 samples (a smooth
    unclipped peak reaches its exact maximum once, briefly; a rail is hit again
    and again, or held). A quantised smooth peak (an ADC reading the same code for a
    few samples at the top of a slow swing) also repeats its maximum, so a plateau
    must be *entered or left steeply*: within ~20 ms (``rate_hz``; 2 samples when not
    given) of its edge the value is at least 2 % of the level away from it (a smooth
    peak slow enough to hold one ADC code for 3 samples moves about one code there).

    Returns
    -------
    fraction : float
        Fraction of samples on a plateau (both signs).
    level_dps : float or None
        The larger plateau level in magnitude, or None when none was found.
    """
    v = np.asarray(values_dps, dtype=float)
    if v.size == 0:
        return 0.0, None
    total, level = 0, None
    for sign in (1.0, -1.0):
        x = sign * v
        top = float(x.max())
        if top < MIN_SATURATION_DPS:
            continue
        starts, lengths = _runs(x >= top - 1e-9 * max(1.0, top))
        long = lengths >= min_run
        starts, lengths = starts[long], lengths[long]
        if lengths.size:
            k = max(2, int(round(0.02 * rate_hz))) if rate_hz else 2
            before = x[np.clip(starts - k, 0, None)]
            after = x[np.clip(starts + lengths - 1 + k, None, x.size - 1)]
            steep = np.maximum(top - before, top - after) >= 0.02 * top
            lengths = lengths[steep]
        if lengths.size >= 2 or (lengths.size == 1 and lengths[0] >= 10):
            total += int(lengths.sum())
            level = top if level is None else max(level, top)
    return total / v.size, level


def _clean(ch: RawChannel, warnings: list[str]) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(ch.t_s, dtype=np.float64)
    v = np.asarray(ch.values, dtype=np.float64)
    if t.shape != v.shape or t.ndim != 1:
        raise ValueError(f"channel {ch.name}: t_s and values must be 1-D of the same length")
    ok = np.isfinite(t) & np.isfinite(v)
    if not ok.all():
        bad = np.flatnonzero(~ok)
        warnings.append(f"{ch.name}: {bad.size} non-finite (NaN) sample(s) dropped, first at t = {t[bad[0]]:.6g} s")
        t, v = t[ok], v[ok]
    absurd, msg = absurd_mask(ch.name, v)
    if msg:
        if absurd.all():
            raise LogFormatError(f"channel {msg}")
        warnings.append(msg)
        t, v = t[~absurd], v[~absurd]
    keep, msgs = monotonic_keep(t, lambda i: f"sample {i} (t = {t[i]:.9g} s)", f"channel {ch.name}")
    warnings += msgs
    if keep is not None:
        t, v = t[keep], v[keep]
    if t.size < 2:
        raise LogTooShort(f"channel {ch.name} has {t.size} usable sample(s); at least {MIN_SAMPLES} are needed")
    return t, v


def _info(ch: RawChannel, t: np.ndarray, v: np.ndarray, shared: dict | None = None
          ) -> tuple[ChannelInfo, np.ndarray, float]:
    """The channel's facts, its new-sample flags and its median step.

    ``shared`` memoises the timestamp facts per time array (channels read from one time column
    share it: its steps and their median are computed once).
    """
    key = id(t)
    if shared is not None and key in shared:
        step, rate, jitter = shared[key]
    else:
        d = np.diff(t)
        step = float(np.median(d))
        dev = np.abs(d - step)
        typical = d[dev <= 0.25 * step]
        rate = _rate_from_step(float(typical.mean()) if typical.size else step)
        jitter = float(1.4826 * np.median(dev))
        if shared is not None:
            shared[key] = (step, rate, jitter)
    if ch.name == "tilt":
        new, period = new_samples(t, v, step)
        held = float(v.size - np.count_nonzero(new)) / v.size  # repeats that are a hold (not a quantised value)
    else:
        new = None
        changed = np.concatenate(([True], v[1:] != v[:-1]))
        held = float(v.size - np.count_nonzero(changed)) / v.size
        period = _update_period(t, changed, step)[0] if held else step
    lo, hi = float(v.min()), float(v.max())
    info = ChannelInfo(
        name=ch.name, source=ch.source, unit=ch.unit, rate_hz=rate, n_samples=int(v.size),
        held_fraction=held, update_rate_hz=rate if held == 0.0 else 1.0 / period,
        jitter_s=jitter, min=lo, max=hi,
        problem=channel_problem(ch.name, ch.source, int(v.size), lo, hi),
    )
    return info, new, step


def _gaps(name: str, t_rel: np.ndarray, step: float, gap_steps: float, warnings: list[str],
          shared: dict | None = None) -> list[Gap]:
    limit = gap_steps * step
    key = (id(t_rel), limit)                # channels of one time column: one pass over its steps
    if shared is not None and key in shared:
        idx = shared[key]
    else:
        idx = np.flatnonzero(np.diff(t_rel) > limit)
        if shared is not None:
            shared[key] = idx
    gaps = [Gap(name, float(t_rel[i]), float(t_rel[i + 1])) for i in idx]
    if gaps:
        longest = max(gaps, key=lambda g: g.duration_s)
        how = "interpolated" if name in ("encoder", "truth") else "held"
        warnings.append(
            f"{name}: {len(gaps)} gap(s) longer than {gap_steps:g} steps ({limit:.3g} s), longest "
            f"{longest.duration_s:.3g} s at t = {longest.start_s:.3f} s; values {how} across them"
        )
    return gaps


def _own_grid(t: np.ndarray, step_s: float, gap_steps: float) -> tuple[np.ndarray, np.ndarray, bool]:
    """The grid on a gyro's own sample times ``t``, held at its median step inside its gaps.

    Returns the grid's times, the index into ``t`` of the gyro sample each grid sample holds,
    and whether any gap was filled.
    """
    d = np.diff(t)
    big = np.flatnonzero(d > gap_steps * step_s)
    if big.size == 0:
        return t, np.arange(t.size), False
    counts = np.ones(t.size, dtype=np.int64)
    counts[big] = np.maximum(np.rint(d[big] / step_s).astype(np.int64), 1)
    src = np.repeat(np.arange(t.size), counts)
    first = np.cumsum(counts) - counts                  # where each gyro sample's block starts
    j = np.arange(src.size) - first[src]                # 0 on the sample itself, 1.. on the held steps
    step = np.zeros(t.size)
    step[big] = d[big] / counts[big]
    return t[src] + j * step[src], src, True


def _hold(t_ns: np.ndarray, at_ns: np.ndarray) -> np.ndarray:
    """Index of the latest sample of ``t_ns`` at or before each time of ``at_ns`` (0 before the first)."""
    return np.maximum(np.searchsorted(t_ns, at_ns, side="right") - 1, 0)


#: The slowest gyro rate (and ``--rate``) a log may have: a tilt rig logs at tens of Hz to kHz; far below, the
#: time column's unit is wrong (ms read as s) and the filters' per-sample noise becomes absurd.
MIN_RATE_HZ = 1.0
#: A log whose span holds more than this many times the gyro's samples (at the gyro's own rate) is mostly gaps.
MAX_GAP_FACTOR = 100.0


def _refuse_mostly_gaps(t_gyro: np.ndarray, gyro_rate_hz: float, span_s: float, source: str) -> None:
    """Refuse a log whose span is mostly one gap (a corrupt time value far from the others), before a grid of
    its length is allocated: more than :data:`MAX_GAP_FACTOR` times the gyro's samples and over a million."""
    n_own = span_s * gyro_rate_hz
    if n_own <= max(MAX_GAP_FACTOR * t_gyro.shape[0], 1e6):
        return
    steps = np.diff(t_gyro)
    i = int(np.argmax(steps))
    raise LogFormatError(
        f"{source + ': ' if source else ''}the gyro's {t_gyro.shape[0]} samples span {span_s:.3g} s, a grid of "
        f"{n_own:.3g} samples at its {gyro_rate_hz:.3g} Hz: mostly gaps (the longest {float(steps[i]):.3g} s, after "
        f"t = {float(t_gyro[i] - t_gyro[0]):.6g} s); a time value far off (a corrupt cell, a wrong unit)?")


def align_channels(
    raw: Mapping[str, RawChannel],
    *,
    rate_hz: float | None = None,
    source: str = "",
    time_source: TimeSource = TimeSource(),
    gap_steps: float = 5.0,
    warnings: Sequence[str] = (),
) -> Log:
    """Align raw channels onto one grid, causally (see the module docstring for the rules).

    Parameters
    ----------
    raw : Mapping of str to RawChannel
        Must hold ``tilt`` and ``gyro``; ``encoder`` and ``truth`` are optional.
    rate_hz : float, optional
        Base rate (the filters' step); default the gyro's own rate. Within
        :data:`OWN_RATE_TOLERANCE` of it the grid stays on the gyro's samples; further away it is
        resampled at this rate, every input held.
    source : str
        Copied into the Log.
    time_source : TimeSource
        The reader's; copied into the Log.
    gap_steps : float
        A step longer than this many median steps of a channel is a gap.
    warnings : sequence of str
        Warnings from the reader, kept first in ``Log.warnings``.

    Returns
    -------
    Log

    Raises
    ------
    ChannelNotFound
        tilt or gyro missing (the message lists the channels there are).
    LogTooShort
        Fewer than 50 grid samples, less than 2 s, or channels not overlapping.
    LogFormatError
        Time going backwards in a channel beyond a few isolated samples.
    """
    missing = [c for c in REQUIRED if c not in raw]
    if missing:
        have = ", ".join(sorted(raw)) or "none"
        raise ChannelNotFound(f"{source + ': ' if source else ''}required channel(s) {', '.join(missing)} "
                              f"missing; channels found: {have}")
    if rate_hz is not None and not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be a positive number, not {rate_hz!r}")
    out_warnings = list(warnings)
    data = {name: _clean(ch, out_warnings) for name, ch in raw.items() if ch is not None}
    shared: dict = {}
    facts = {name: _info(raw[name], t, v, shared) for name, (t, v) in data.items()}
    infos = {name: f[0] for name, f in facts.items()}
    out_warnings += [info.problem for info in infos.values() if info.problem]
    spanning = [c for c in ("tilt", "gyro", "encoder") if c in data]
    start = max(float(data[c][0][0]) for c in spanning)
    end = min(float(data[c][0][-1]) for c in spanning)
    rate = float(rate_hz) if rate_hz is not None else infos["gyro"].rate_hz
    if rate_hz is not None:
        out_warnings += _far_rate(rate, infos)
    if end <= start:
        raise LogTooShort(f"{source + ': ' if source else ''}the channels {', '.join(spanning)} do not overlap in time")
    if infos["gyro"].rate_hz < MIN_RATE_HZ:
        r = infos["gyro"].rate_hz
        raise LogFormatError(f"{source + ': ' if source else ''}the gyro logs at {r:.3g} Hz (a median step of "
                             f"{1 / r:.3g} s): no tilt rig logs below {MIN_RATE_HZ:g} Hz; is the time in another unit "
                             "(--unit time=ms, us or ns)?")
    _refuse_mostly_gaps(data["gyro"][0], infos["gyro"].rate_hz, end - start, source)
    rel_t: dict = {}                                    # one relative time array per shared time column
    rel = {c: (rel_t[id(t)] if id(t) in rel_t else rel_t.setdefault(id(t), t - start), v)
           for c, (t, v) in data.items()}
    gaps: list[Gap] = []
    for c, (t, _) in rel.items():
        gaps += _gaps(c, t, facts[c][2], gap_steps, out_warnings, shared)

    ns_memo: dict = {}

    def ns_of(c: str) -> np.ndarray:
        """The channel's times in integer ns from the origin: holds compare the source's clock exactly."""
        t = data[c][0]
        if id(t) not in ns_memo:
            ns_memo[id(t)] = np.rint(t * 1e9).astype(np.int64)
        return ns_memo[id(t)]

    t_g, v_g = rel["gyro"]
    own = abs(rate / infos["gyro"].rate_hz - 1.0) <= OWN_RATE_TOLERANCE
    if own:
        lo = int(np.searchsorted(t_g, 0.0, side="left"))
        hi = int(np.searchsorted(t_g, end - start, side="right"))
        grid, src, filled = _own_grid(t_g[lo:hi], facts["gyro"][2], gap_steps)
        src += lo
        gyro = v_g[src]
        grid_ns = ns_of("gyro")[src]                    # each gyro sample's own stamp
        if filled:                                      # the held steps in a gap: the times they would have had
            held = np.concatenate(([False], src[1:] == src[:-1]))
            grid_ns[held] = np.rint((grid[held] + start) * 1e9).astype(np.int64)
    else:
        lo = hi = 0
        filled = False
        n_grid = int(np.floor((end - start) * rate + 0.01)) + 1
        check_grid_fits(n_grid, rate, source)  # a --rate of the user's: refused before any array of its length
        grid = np.arange(n_grid, dtype=np.float64) / rate
        grid_ns = np.rint((grid + start) * 1e9).astype(np.int64)
        gyro = v_g[_hold(ns_of("gyro"), grid_ns)]
    n = grid.shape[0]
    duration = n / rate
    if n < MIN_SAMPLES or duration < MIN_DURATION_S:
        raise LogTooShort(f"{source + ': ' if source else ''}log too short: {n} samples, {duration:.3g} s where "
                          f"tilt, gyro{' and encoder' if 'encoder' in data else ''} overlap; at least "
                          f"{MIN_SAMPLES} samples and {MIN_DURATION_S:g} s are needed")

    def same_samples(c: str) -> bool:
        """The channel shares the gyro's time column and the grid is exactly the gyro's samples."""
        return own and not filled and rel[c][0] is t_g

    v_tilt = rel["tilt"][1]
    idx = np.arange(lo, hi) if same_samples("tilt") else _hold(ns_of("tilt"), grid_ns)
    cnew = np.cumsum(facts["tilt"][1])
    tilt_new = np.empty(n, dtype=bool)
    tilt_new[0] = True
    tilt_new[1:] = cnew[idx[1:]] > cnew[idx[:-1]]

    def interp(c: str) -> np.ndarray | None:
        if c not in rel:
            return None
        t, v = rel[c]
        if same_samples(c):
            return v[lo:hi].copy()
        return np.interp(grid, t, v)

    t_g = data["gyro"][0]
    g_rate = (t_g.size - 1) / (t_g[-1] - t_g[0]) if t_g.size > 1 and t_g[-1] > t_g[0] else None
    frac, level = gyro_saturation(data["gyro"][1], rate_hz=g_rate)
    if level is not None:
        out_warnings.append(f"gyro: saturates at about {level:.4g} deg/s; {100 * frac:.2g} % of its samples are "
                            "on the plateau (the rates beyond it are lost; `model` rebuilds the clipped peaks)")
    origins = {raw[c].t0_ns for c in data}
    origin = origins.pop() if len(origins) == 1 else None
    t_rel_ns = grid_ns - grid_ns[0]
    t_s = t_rel_ns.astype(np.float64)
    t_s /= 1e9
    return Log(
        t_s=t_s, tilt_deg=v_tilt[idx], gyro_dps=gyro, encoder_deg=interp("encoder"),
        truth_deg=interp("truth"), tilt_new=tilt_new, sample_rate_hz=rate, source=source,
        time_source=time_source, channels=infos, gaps=tuple(gaps), gyro_saturation_fraction=frac,
        gyro_saturation_dps=level, warnings=tuple(out_warnings),
        t0_ns=(origin if origin is not None else 0) + int(grid_ns[0]), t_rel_ns=t_rel_ns,
    )
