"""The time series of ``report.html``, packed: every sample of a log, or its finest min/max envelope a size bound allows.

A series is quantised (``round(y / quantum)``, a quantum far below what a person reads: 1e-4 deg),
delta-coded as int32, its four bytes split into planes (the high bytes of small steps are all 0 or
0xFF, and compress to almost nothing), deflated (zlib) and base64'd; the page inflates it with the
browser's own ``DecompressionStream`` (no library, no network). NaN samples (gaps) travel as runs.

A log of up to :data:`FULL_SAMPLES` samples (10 min at 1 kHz) keeps every sample. A longer one keeps
every sample too while its packed series fit :data:`BUDGET_BYTES`; else each series becomes the
min/max envelope of buckets of ``bucket`` samples (2 points a bucket, in time order), ``bucket`` the
smallest power of two whose packed size fits -- the page says so. The page builds coarser levels
from the finest one it gets and shows, at each zoom, the finest level that fits the plot's width.

numpy only (no matplotlib): the report's parent process packs while the workers draw.
"""

from __future__ import annotations

import base64
import math
import zlib
from dataclasses import dataclass

import numpy as np

__all__ = ["PackedSeries", "PackedLog", "pack_log", "encode", "decode", "minmax_pairs", "FULL_SAMPLES",
           "BUDGET_BYTES", "QUANTUM"]

#: Logs of up to this many samples keep every sample, whatever their size (10 min at 1 kHz).
FULL_SAMPLES = 600_000
#: The packed series of one page at most, bytes (base64 text): the page with its figures and script stays <= 20 MB.
BUDGET_BYTES = 17_500_000
#: Quantum of a series (deg, deg/s): 1e-4, below anything a plot shows or a sensor resolves.
QUANTUM = 1e-4
#: Samples per block of a pass (no temporary of a log's length).
_BLOCK = 1 << 18


@dataclass(frozen=True)
class PackedSeries:
    """One series as the page gets it.

    ``key``: its id in the page; ``label``, ``color``, ``dash`` (a canvas dash list), ``width``: its
    look; ``panel``: the plot it belongs to; ``shown``: drawn when the page opens (else in the legend,
    one click away); ``data``: the packed values (:func:`encode`), or None for a series the page
    derives itself (``minus``: ``derive[0] - derive[1]``, at full resolution only); ``quantum`` and
    ``nan_runs`` (``[start, length]`` pairs) as :func:`encode` made them.
    """

    key: str
    label: str
    color: str
    dash: tuple[float, ...]
    width: float
    panel: str
    shown: bool
    data: str | None
    quantum: float
    nan_runs: tuple[tuple[int, int], ...]
    derive: tuple[str, str] | None = None

    def to_dict(self) -> dict:
        return {"key": self.key, "label": self.label, "color": self.color, "dash": list(self.dash),
                "width": self.width, "panel": self.panel, "shown": self.shown, "data": self.data,
                "quantum": self.quantum, "nan_runs": [list(r) for r in self.nan_runs],
                "derive": None if self.derive is None else list(self.derive)}


@dataclass(frozen=True)
class PackedLog:
    """A log's series for the page: samples ``t0_s + i dt_s``; ``bucket`` 1 (every sample) or the envelope's."""

    t0_s: float
    dt_s: float
    n_samples: int
    bucket: int
    series: tuple[PackedSeries, ...]
    panels: tuple[tuple[str, str], ...]          # (key, title), in page order
    window_s: tuple[float, float]                # the evaluation window (the warm-up before it is shaded)

    @property
    def n_bytes(self) -> int:
        return sum(len(s.data or "") for s in self.series)

    @property
    def resolution_words(self) -> str:
        """What the page can show at its finest, in words."""
        if self.bucket == 1:
            return "every sample of the log"
        return (f"the min/max envelope of {self.bucket} samples ({1e3 * self.bucket * self.dt_s:.3g} ms), "
                f"the finest that keeps this page under its size bound ({BUDGET_BYTES / 1e6:.1f} MB of data)")

    def to_dict(self) -> dict:
        return {"t0_s": self.t0_s, "dt_s": self.dt_s, "n_samples": self.n_samples, "bucket": self.bucket,
                "series": [s.to_dict() for s in self.series], "panels": [list(p) for p in self.panels],
                "window_s": list(self.window_s), "resolution": self.resolution_words}


def minmax_pairs(y: np.ndarray, bucket: int, minus: np.ndarray | None = None) -> np.ndarray:
    """``y - minus`` as the min and max of each bucket of ``bucket`` samples, the earlier of the two first.

    Shape ``(2 * ceil(n / bucket),)``; a bucket with a NaN keeps its NaN (a gap); the last bucket
    may be shorter. In blocks (no temporary of the series' length).
    """
    n = y.size
    nb = -(-n // bucket)
    out = np.empty((nb, 2))
    rows = max(1, _BLOCK // bucket)
    for r0 in range(0, nb, rows):
        r1 = min(nb, r0 + rows)
        i0, i1 = r0 * bucket, min(n, r1 * bucket)
        seg = y[i0:i1] if minus is None else y[i0:i1] - minus[i0:i1]
        pad = (r1 - r0) * bucket - seg.size
        if pad:
            seg = np.concatenate([seg, np.full(pad, seg[-1])])
        part = seg.reshape(r1 - r0, bucket)
        imin, imax = part.argmin(axis=1), part.argmax(axis=1)
        k = np.arange(part.shape[0])
        first, second = np.minimum(imin, imax), np.maximum(imin, imax)
        out[r0:r1, 0] = part[k, first]
        out[r0:r1, 1] = part[k, second]
    return out.ravel()


def encode(y: np.ndarray, quantum: float = QUANTUM, level: int = 1) -> tuple[str, float, tuple[tuple[int, int], ...]]:
    """``(text, quantum, nan_runs)``: ``y`` quantised, delta-coded int32, byte planes, zlib, base64.

    The quantum grows (by powers of ten) when ``|y| / quantum`` would not fit an int32 step. NaN runs
    are ``(start, length)``; their samples hold the previous value (so the deltas stay small). zlib
    level 1: a quarter of level 6's time for ~6 % more bytes (measured on a 600 000-sample estimate).
    """
    y = np.asarray(y, dtype=float)
    nan = np.isnan(y)
    runs: list[tuple[int, int]] = []
    if nan.any():
        edges = np.flatnonzero(np.diff(np.concatenate([[0], nan.view(np.int8), [0]])))
        runs = [(int(a), int(b - a)) for a, b in zip(edges[::2], edges[1::2])]
        y = y.copy()
        if nan[0]:
            first = np.flatnonzero(~nan)
            y[: (first[0] if first.size else y.size)] = y[first[0]] if first.size else 0.0
            nan = np.isnan(y)
        idx = np.where(~nan, np.arange(y.size), 0)
        np.maximum.accumulate(idx, out=idx)
        y = y[idx]                        # forward fill
    big = float(np.max(np.abs(y))) if y.size else 0.0
    if not math.isfinite(big):
        raise ValueError("a series to pack holds an infinite value")
    while big / quantum > 2.0**30:
        quantum *= 10.0
    q = np.rint(y / quantum).astype(np.int64)
    d = np.diff(q, prepend=np.int64(0)).astype("<i4")
    planes = d.view(np.uint8).reshape(-1, 4).T.copy()      # byte planes: low bytes, ..., high bytes
    text = base64.b64encode(zlib.compress(planes.tobytes(), level)).decode("ascii")
    return text, quantum, tuple(runs)


def decode(text: str, quantum: float, nan_runs=()) -> np.ndarray:
    """The inverse of :func:`encode` (what the page does in JavaScript): for the tests."""
    raw = np.frombuffer(zlib.decompress(base64.b64decode(text)), dtype=np.uint8)
    d = raw.reshape(4, -1).T.copy().view("<i4").ravel()
    y = np.cumsum(d.astype(np.int64)) * quantum
    for a, n in nan_runs:
        y[a : a + n] = np.nan
    return y


def _raw_bytes_per_sample(arrays) -> float:
    """The packed bytes a sample of ``arrays`` (``(y, minus)`` pairs) takes at full resolution, from 1/16 of them.

    Sixteen evenly spread stretches of 16384 samples each per series (large enough for zlib to reach
    its ratio on them).
    """
    total = 0.0
    for y, minus in arrays:
        n, chunk = y.size, min(y.size, 1 << 14)
        starts = np.linspace(0, n - chunk, 16).astype(int) if n > 16 * chunk else [0]
        got = seen = 0
        for s in starts:
            part = y[s : s + chunk] if minus is None else y[s : s + chunk] - minus[s : s + chunk]
            got += len(encode(part)[0])
            seen += part.size
        total += got / max(seen, 1)
    return total


def pack_log(arrays: dict[str, tuple[np.ndarray, np.ndarray | None]], looks: dict[str, dict], *, t0_s: float,
             dt_s: float, panels, window_s, budget_bytes: int = BUDGET_BYTES,
             full_samples: int = FULL_SAMPLES) -> PackedLog:
    """Pack a log's series for the page.

    Parameters
    ----------
    arrays : dict
        key -> ``(y, minus)``: the series is ``y - minus`` (``minus`` None: ``y``), each of the log's length.
        A key whose look has ``derive`` and whose ``minus`` is given is derived by the page at full
        resolution (not packed) and packed at an envelope's.
    looks : dict
        key -> the :class:`PackedSeries` fields other than the data (``label``, ``color``, ``dash``,
        ``width``, ``panel``, ``shown``, optionally ``derive``).
    t0_s, dt_s : float
        The time of sample 0 and the grid's period.
    panels : sequence of (key, title)
        The plots, in page order.
    window_s : tuple of float
        The evaluation window.
    budget_bytes : int
        The packed series' size bound for a log longer than ``full_samples``.
    """
    n = next(iter(arrays.values()))[0].size
    bucket = 1
    if n > full_samples:
        stored = [(y, m) for k, (y, m) in arrays.items() if not (looks[k].get("derive") and m is not None)]
        raw = _raw_bytes_per_sample(stored) * n
        if raw > 0.95 * budget_bytes:
            # every series packed as 2 points a bucket (the derived ones too): about 2/bucket of the
            # samples, each dearer than a sample (the envelope's points are less alike) -- a first guess
            per = _raw_bytes_per_sample(list(arrays.values())) * n * 2.0 * 1.5
            bucket = 2
            while per / bucket > 0.9 * budget_bytes and bucket < n:
                bucket *= 2
    tried: dict[int, PackedLog] = {}
    while True:
        packed = _pack_at(arrays, looks, bucket, n, t0_s, dt_s, panels, window_s)
        tried[bucket] = packed
        if n <= full_samples or bucket >= n:
            return packed
        if packed.n_bytes > budget_bytes:
            bucket *= 2                     # one level coarser
            continue
        finer = bucket // 2
        # halving the bucket doubles the points: try it while that can still fit
        if finer >= 1 and finer not in tried and 2.0 * packed.n_bytes <= 1.02 * budget_bytes:
            bucket = finer
            continue
        fits = [b for b, p in tried.items() if p.n_bytes <= budget_bytes]
        return tried[min(fits)] if fits else packed


def _pack_at(arrays, looks, bucket, n, t0_s, dt_s, panels, window_s) -> PackedLog:
    """Every series of ``arrays`` packed at ``bucket``."""
    series = []
    for k, (y, minus) in arrays.items():
        look = dict(looks[k])
        derive = look.pop("derive", None)
        if bucket == 1 and derive is not None and minus is not None:
            series.append(PackedSeries(k, data=None, quantum=QUANTUM, nan_runs=(), derive=tuple(derive), **look))
            continue
        vals = (y if minus is None else _difference(y, minus)) if bucket == 1 else minmax_pairs(y, bucket, minus)
        text, q, runs = encode(vals)
        series.append(PackedSeries(k, data=text, quantum=q, nan_runs=runs, **look))
    return PackedLog(t0_s=float(t0_s), dt_s=float(dt_s), n_samples=int(n), bucket=bucket, series=tuple(series),
                     panels=tuple((str(a), str(b)) for a, b in panels),
                     window_s=(float(window_s[0]), float(window_s[1])))


def _difference(y: np.ndarray, minus: np.ndarray) -> np.ndarray:
    return y - minus
