"""Which channel is which: swapped columns, a tilt in the wrong unit or sign, the tilt's gain -- as findings.

These checks run on the log itself (not on its identification: a swapped log often cannot be
identified at all), cheaply, and name the one fix the data points to:

* **tilt and encoder swapped** (``map.swap_tilt_encoder``): the gyro is the arbiter. The rate of the
  true angle follows the gyro with no delay; a tilt sensor's follows it late (its pure delay and
  lag). When the channel read as the encoder follows the gyro clearly later (30 ms, 3 samples)
  than the channel read as the tilt, and the "tilt" follows it within 60 ms (as a true angle
  does), the two are swapped: ``--map tilt=<the encoder's column> --map encoder=<the tilt's column>``.
* **gyro and encoder swapped** (``map.swap_gyro_encoder``): the column read as the gyro is an angle
  the tilt follows (correlation and amplitude), the column read as the encoder is not, and the
  "encoder" integrated is the "gyro" (positively correlated, amplitude within 2.5x, both high-passed
  at 0.1 Hz: no derivative of a channel that may be a stepped angle).
* **a tilt in another unit or sign** (``tilt.unit``, ``tilt.sign``): the tilt's swing against the
  encoder's is pi/180 (a tilt in rad read as deg: ``--unit tilt=rad``) or 180/pi, or it turns the
  other way.
* **the tilt's gain** (``tilt.gain``, a warning): from the time-domain fit, with its 90 % interval;
  said only when the interval excludes 1 by :data:`GAIN_MARGIN` (a short log's wide interval does not
  warn).

A swap, when found, is the only finding of these (and the caller drops the gyro's sign / unit
findings, which a swap explains): never two contradictory fixes at once.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal, stats

from tiltlog.findings import Finding
from tiltlog.log import Log

__all__ = ["check_channels", "tilt_gain_finding", "map_value", "combine", "GAIN_MARGIN"]

_RAD = 180.0 / math.pi
_SMOOTH_HZ = 4.0
_MAX_LAG_S = 1.0
_LEAD_S = 0.03
#: The true angle follows the gyro within this (the gyro's lag, a reference's latency).
_TRUE_LAG_S = 0.06
_HIGHPASS_HZ = 0.1
_WORK_RATE_HZ = 100.0
_MATCH = 0.9
#: The tilt-gain warning needs the 90 % interval to exclude 1 by this much.
GAIN_MARGIN = 0.1


def map_value(log: Log, channel: str) -> str:
    """What ``--map CHANNEL=...`` takes for the source ``channel`` was read from (a CSV column, an MCAP path)."""
    info = log.channels.get(channel)
    src = getattr(info, "source", "") or ""
    if src.startswith("column "):   # csv.py's "column 'name'" (the repr of the header cell)
        import ast

        try:
            return str(ast.literal_eval(src[len("column "):]))
        except (ValueError, SyntaxError):
            return src[len("column "):].strip("'\"")
    return src or channel.upper()


def _smooth(x: np.ndarray, fs: float) -> np.ndarray:
    sos = signal.butter(2, min(_SMOOTH_HZ, 0.4 * fs), fs=fs, output="sos")
    return signal.sosfiltfilt(sos, signal.detrend(np.asarray(x, dtype=float)))


def _xcorr(a: np.ndarray, b: np.ndarray, fs: float, lo_s: float, hi_s: float) -> tuple[float, float]:
    """``(lag_s, r)``: the lag of ``a`` behind ``b`` in ``[lo_s, hi_s]`` where their correlation peaks (in
    magnitude), and the correlation there (signed)."""
    a = a - a.mean()
    b = b - b.mean()
    n = a.size
    den = math.sqrt(float(a @ a) * float(b @ b))
    if den == 0 or n < 8:
        return math.nan, 0.0
    nfft = 1 << int(math.ceil(math.log2(2 * n)))
    c = np.fft.irfft(np.fft.rfft(a, nfft) * np.conj(np.fft.rfft(b, nfft)), nfft)
    lags = np.arange(int(math.floor(lo_s * fs)), int(math.ceil(hi_s * fs)) + 1)
    lags = lags[np.abs(lags) < n // 2]
    if lags.size == 0:
        return math.nan, 0.0
    vals = c[lags % nfft] / den
    k = int(np.argmax(np.abs(vals)))
    lag = float(lags[k])
    if 0 < k < lags.size - 1:  # parabolic refinement of the peak
        y0, y1, y2 = np.abs(vals[k - 1:k + 2])
        d = y0 - 2 * y1 + y2
        if d != 0:
            lag += 0.5 * (y0 - y2) / d
    return lag / fs, float(vals[k])


def _unit_name(unit: str) -> str:
    return unit.lstrip("+-") or "deg"


def check_channels(log: Log) -> tuple[Finding, ...]:
    """The swap and tilt-unit findings of a log with an encoder (empty without one, or when all is well)."""
    if log.encoder_deg is None or log.n_samples < 64:
        return ()
    fs = float(log.sample_rate_hz)
    q = max(1, int(fs // _WORK_RATE_HZ))  # block means of q samples (an anti-alias filter for the 4 Hz the checks use)
    m = log.n_samples // q

    def reduced(x):
        x = np.asarray(x, dtype=float)
        return x[:m * q].reshape(m, q).mean(axis=1) if q > 1 else x

    fs /= q
    tilt, enc, gyro = (_smooth(reduced(x), fs) for x in (log.tilt_deg, log.encoder_deg, log.gyro_dps))
    if not (np.std(tilt) > 0 and np.std(enc) > 0 and np.std(gyro) > 0):
        return ()
    d_tilt, d_enc, d_gyro = (np.gradient(x) * fs for x in (tilt, enc, gyro))

    # gyro <-> encoder: is the "gyro" the angle the tilt follows, and the "encoder" its rate?
    def follows(x):
        lag, r = _xcorr(tilt, x, fs, -0.05, 0.5)
        amp = float(np.std(tilt) / np.std(x))   # a slow tilt sensor on a fast swing reads a third of it
        inside = -0.05 + 1.5 / fs < lag < 0.5 - 1.5 / fs   # a peak, not the window's edge (a quarter period away)
        return r if inside and 0.2 <= amp <= 5.0 else 0.0

    on_gyro, on_enc = follows(gyro), follows(enc)
    # the "encoder" integrated against the "gyro" (no derivative of a channel that may be a stepped angle)
    hp = signal.butter(2, _HIGHPASS_HZ, btype="highpass", fs=fs, output="sos")
    ienc = signal.sosfiltfilt(hp, np.cumsum(enc) / fs)
    igyro = signal.sosfiltfilt(hp, gyro)
    _, r_rate = _xcorr(ienc, igyro, fs, -0.05, 0.05)
    amp_rate = float(np.std(ienc) / np.std(igyro))
    if on_gyro > _MATCH and on_gyro > on_enc + 0.05 and r_rate > _MATCH and 0.4 <= amp_rate <= 2.5:
        a, b = map_value(log, "encoder"), map_value(log, "gyro")
        fix = f"--map gyro={a} --map encoder={b}"
        return (Finding("map.swap_gyro_encoder", "block", "gyro",
                        f"gyro and encoder look swapped: the tilt follows the channel read as the gyro (an angle, "
                        f"r = {on_gyro:.2f}) and the channel read as the encoder is its rate (r = {r_rate:.2f}); "
                        f"read them with {fix}", fix),)

    # tilt <-> encoder: who follows the gyro late?
    lag_t, r_t = _xcorr(d_tilt, gyro, fs, -_MAX_LAG_S, _MAX_LAG_S)
    lag_e, r_e = _xcorr(d_enc, gyro, fs, -_MAX_LAG_S, _MAX_LAG_S)
    if abs(r_t) > 0.6 and abs(r_e) > 0.6 and lag_e - lag_t > max(_LEAD_S, 3.0 / fs) and lag_t < _TRUE_LAG_S:
        a, b = map_value(log, "encoder"), map_value(log, "tilt")
        fix = f"--map tilt={a} --map encoder={b}"
        return (Finding("map.swap_tilt_encoder", "block", "tilt",
                        f"tilt and encoder look swapped: the channel read as the encoder follows the gyro "
                        f"{1e3 * (lag_e - lag_t):.0f} ms later than the one read as the tilt (a tilt sensor lags, an "
                        f"encoder does not); read them with {fix}", fix),)

    # the tilt's unit and sign against the encoder, at the lag their rates say (the half-period lag of a
    # swing would read an anti-correlation)
    lag = lag_t - lag_e
    k = int(round(lag * fs))
    if not (math.isfinite(lag) and abs(k) < tilt.size // 2):
        return ()
    a, b = (tilt[k:], enc[:enc.size - k]) if k >= 0 else (tilt[:k], enc[-k:])
    r = float(np.corrcoef(a, b)[0, 1])
    if not abs(r) >= 0.5:
        return ()
    ratio = float(np.std(tilt) / np.std(enc))
    unit = log.channels["tilt"].unit if "tilt" in log.channels else "deg"
    negative = unit.startswith("-") != (r < 0)
    sign = "-" if negative else ""
    if 1 / (1.5 * _RAD) < ratio < 1.5 / _RAD and _unit_name(unit) == "deg":
        fix = f"--unit tilt={sign}rad"
        return (Finding("tilt.unit", "block", "tilt",
                        f"the tilt swings {1 / ratio:.3g}x less than the encoder: it is in rad, read as deg; "
                        f"read it with {fix}", fix),)
    if _RAD / 1.5 < ratio < 1.5 * _RAD and _unit_name(unit) == "rad":
        fix = f"--unit tilt={sign}deg"
        return (Finding("tilt.unit", "block", "tilt",
                        f"the tilt swings {ratio:.3g}x more than the encoder: it is in deg, read as rad; "
                        f"read it with {fix}", fix),)
    if r < 0:
        fix = f"--unit tilt={sign}{_unit_name(unit)}"
        return (Finding("tilt.sign", "block", "tilt",
                        f"the tilt is anti-correlated with the encoder (r = {r:.2f}): its sign is flipped; "
                        f"read it with {fix}", fix),)
    return ()


def tilt_gain_finding(refined, bode_gain: float = math.nan) -> Finding | None:
    """The ``tilt.gain`` warning from a time-domain fit (:class:`tiltlog.sysid.refine.TimeDomainFit`), or None.

    The gain of ``tilt ~ g model(encoder) + c`` over the fit's stretches (an offset per stretch, no
    prior), its 90 % interval from the block-summed sandwich (blocks of 2 s); said only when the
    interval lies outside ``[1 - GAIN_MARGIN, 1 + GAIN_MARGIN]`` and the Bode fit's low-frequency gain
    ``bode_gain`` (an estimate with other weaknesses: a short log, a stepped reference) is off to the
    same side by the margin too.
    """
    from tiltlog.sysid.intervals import BLOCK_S, LEVEL, block_sandwich

    stretches = getattr(refined, "stretches", ()) or ()
    xs, ys, blocks = [], [], []
    b0 = 0
    for st in stretches:
        use = np.asarray(st.use, dtype=bool)
        if np.count_nonzero(use) < 16:
            continue
        x = np.asarray(st.pred(refined.model), dtype=float)[use]
        y = np.asarray(st.y, dtype=float)[use]
        xs.append(x - x.mean())
        ys.append(y - y.mean())
        blk = (np.flatnonzero(use) / (st.fs * BLOCK_S)).astype(np.int64)
        blocks.append(blk - blk.min() + b0)
        b0 = int(blocks[-1].max()) + 1
    if not xs:
        return None
    x, y, block = np.concatenate(xs), np.concatenate(ys), np.concatenate(blocks)
    sxx = float(x @ x)
    if sxx <= 0:
        return None
    g = float(x @ y) / sxx
    cov, nb = block_sandwich(x[:, None], y - g * x, block)
    t = stats.t.ppf(0.5 + LEVEL / 2, max(nb - 1, 1))
    half = float(t * math.sqrt(max(float(cov[0, 0]), 0.0)))
    lo, hi = g - half, g + half
    if lo <= 1 + GAIN_MARGIN and hi >= 1 - GAIN_MARGIN:
        return None
    if not (math.isfinite(bode_gain) and (bode_gain - 1) * (g - 1) > 0 and abs(bode_gain - 1) > GAIN_MARGIN):
        return None
    return Finding("tilt.gain", "warn", "tilt",
                   f"the tilt reads {g:.2f}x the encoder (90 %: {lo:.2f}-{hi:.2f}, over {nb} blocks): check its "
                   f"scale factor")


def combine(channel: tuple[Finding, ...], gyro: tuple[Finding, ...], *others: Finding) -> tuple[Finding, ...]:
    """The findings of a log, with one fix per mistake: a swap explains the gyro's sign / unit / scale and the
    tilt's gain (they are left out); a tilt in the wrong unit or sign explains its gain."""
    codes = {f.code for f in channel}
    swapped = any(c.startswith("map.swap_") for c in codes)
    out = list(channel)
    for f in gyro:
        if swapped and f.code in ("gyro.sign", "gyro.unit", "gyro.scale"):
            continue
        out.append(f)
    for f in others:
        if f.code == "tilt.gain" and (swapped or codes & {"tilt.unit", "tilt.sign"}):
            continue
        if f.code == "tilt.leads" and swapped:
            continue
        out.append(f)
    return tuple(out)
