"""What the report's figures show, as data: decimated lines, limits, spans and labels (no matplotlib here).

Each ``*_figure(analysis)`` reads a :class:`~tiltlog.analysis.LogAnalysis` and returns a
:class:`FigureSpec`. The full-length arrays stay where the analysis is; only their envelopes (a few
thousand points a line, :func:`~tiltlog.render.envelope.envelope`) go into the spec, so it pickles
in a millisecond and a figure can be drawn in another process -- the report's figure workers
(:mod:`tiltlog.commands.report`) -- or here, by :func:`tiltlog.render.figures.draw`. Limits and
labels are computed from the full arrays, never from the envelopes.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from tiltlog.methods import REGISTRY
from tiltlog.render.bode_data import bode_spec
from tiltlog.render.envelope import envelope, largest_change_start, largest_range_start, spread_percentiles

__all__ = ["Line", "Span", "HLine", "Panel", "FigureSpec", "delay_figure", "gyro_drift_figure",
           "comparison_figure", "errors_figure", "gyro_bias_figure", "figure_keys", "figure_specs", "zoom_window",
           "delay_window", "fused_methods", "EARLY_FIGURES"]

_COLORS = {"encoder": "black", **{name: m.colour for name, m in REGISTRY.items()}}

#: Figures drawn from the log, its identification and the "before" references alone (the others need
#: every method): :func:`figure_specs` of an analysis whose references alone have run gives these.
EARLY_FIGURES = ("delay", "gyro_drift", "bode")


@dataclass(frozen=True, eq=False)
class Line:
    """One drawn line: its points (already decimated) and its look (``color`` None: matplotlib's cycle)."""

    t_s: np.ndarray
    y: np.ndarray
    label: str
    color: str | None = None
    lw: float = 1.0
    ls: str = "-"
    alpha: float | None = None


@dataclass(frozen=True, eq=False)
class Span:
    """A shaded time span, ``x0`` to ``x1`` seconds."""

    x0_s: float
    x1_s: float
    color: str
    zorder: float | None = None


@dataclass(frozen=True, eq=False)
class HLine:
    """A horizontal reference line."""

    y: float
    color: str
    lw: float
    ls: str = "-"
    label: str | None = None


@dataclass(frozen=True, eq=False)
class Panel:
    """One axes: lines (drawn in order, so in the legend's order), its labels, limits (None: automatic),
    shaded spans, reference lines and a boxed note at its top right."""

    lines: tuple[Line, ...]
    title: str | None = None
    xlabel: str | None = "time [s]"
    ylabel: str = "angle [deg]"
    xlim: tuple[float, float] | None = None
    ylim: tuple[float, float] | None = None
    spans: tuple[Span, ...] = ()
    hlines: tuple[HLine, ...] = ()
    note: str | None = None


@dataclass(frozen=True, eq=False)
class FigureSpec:
    """A figure of stacked panels.

    ``legend``: ``"below"`` (the first panel's legend under the figure, which grows to hold it),
    ``"right"`` (right of the first panel, in a margin) or ``"none"``. ``hspace_in``: the gap
    between panels in inches (None: the layout's default).
    """

    panels: tuple[Panel, ...]
    panel_height_in: float = 4.0
    sharex: bool = True
    legend: str = "below"
    hspace_in: float | None = None


def _line(t: np.ndarray, y: np.ndarray, name: str, label: str | None = None, minus: np.ndarray | None = None,
          **look) -> Line:
    tt, yy = envelope(t, y, minus=minus)
    return Line(tt, yy, name if label is None else label, _COLORS.get(name), **look)


def fused_methods(analysis) -> list[str]:
    """The methods of ``analysis`` other than the "before" references (those ``--methods`` chose)."""
    return [m for m in analysis.results if REGISTRY[m].fused]


def zoom_window(analysis, span_s: float | None = None) -> slice:
    """A window of the log where the lag shows: centred on the fastest reference motion after warm-up."""
    log = analysis.log
    ref = log.encoder_deg if log.encoder_deg is not None else analysis.results["gyro"].estimate.theta_deg
    fs = log.sample_rate_hz
    gd = analysis.identified.group_delay_s if analysis.identified is not None else 0.5
    if span_s is None:
        span_s = float(np.clip(10 * gd, 4.0, 12.0))
    span = int(span_s * fs)
    n = log.n_samples
    if n <= span:
        return slice(0, n)
    w = analysis.window
    seg = ref[w.start : w.stop] if w.stop - w.start > 2 else ref
    # The largest change over ~1 s (a moving sum of |steps|): one noisy sample does not decide.
    k = max(1, min(int(fs), seg.size - 1))
    centre = (w.start if seg is not ref else 0) + largest_change_start(seg, k) + k // 2
    start = int(np.clip(centre - span // 2, 0, n - span))
    return slice(start, start + span)


def delay_window(analysis, span_s: float | None = None) -> slice:
    """A window where the tilt sensor itself moves most (its range over ~1 s, moved back by the group delay).

    The fastest reference motion (:func:`zoom_window`) can lie above the sensor's bandwidth, where its
    output barely moves and no shift lines it up with the reference; the delay shows where it follows.
    """
    log = analysis.log
    ident = analysis.identified
    if ident is None:
        return zoom_window(analysis, span_s)
    fs = log.sample_rate_hz
    n = log.n_samples
    gd = ident.group_delay_s
    span = int((float(np.clip(10 * gd, 4.0, 12.0)) if span_s is None else span_s) * fs)
    if n <= span:
        return slice(0, n)
    lag = ident.group_delay_samples(fs)
    w = analysis.window
    lo, hi = (w.start, w.stop) if w.stop - w.start > 2 else (0, n)
    hi = min(hi, n - lag)
    if hi - lo < 2:
        return zoom_window(analysis, span_s)
    moved = log.tilt_deg[lo + lag : hi + lag]       # on the reference's time
    k = max(1, min(int(fs), moved.size))
    centre = lo + largest_range_start(moved, k)
    start = int(np.clip(centre - span // 2, 0, n - span))
    return slice(start, start + span)


def delay_figure(analysis) -> FigureSpec:
    """Paper Fig. 3: encoder and raw tilt sensor, zoomed where the sensor moves most, the group delay annotated."""
    log = analysis.log
    sl = delay_window(analysis)
    t = log.t_s[sl]
    if log.encoder_deg is not None:
        lines = [_line(t, log.encoder_deg[sl], "encoder", lw=1.5)]
    else:
        lines = [_line(t, analysis.results["gyro"].estimate.theta_deg[sl], "gyro", lw=1.2)]
    lines.append(_line(t, log.tilt_deg[sl], "tilt", lw=1.2))
    ident = analysis.identified
    if ident is not None:
        # The same tilt moved back by the group delay: if it lies on the reference, the delay is right.
        n = ident.group_delay_samples(log.sample_rate_hz)
        if 0 < n < log.n_samples:
            idx = np.arange(sl.start, sl.stop)
            ok = idx + n < log.n_samples
            lines.append(Line(t[ok], log.tilt_deg[idx[ok] + n],
                              f"tilt moved back by the group delay ({1e3 * ident.group_delay_s:.0f} ms)",
                              _COLORS["tilt"], lw=1.0, ls="--", alpha=0.7))
        title = (f"Tilt sensor vs reference: pure delay {1e3 * ident.delay_s:.0f} ms, "
                 f"group delay {1e3 * ident.group_delay_s:.0f} ms "
                 f"({ident.group_delay_samples(log.sample_rate_hz)} samples at {log.sample_rate_hz:g} Hz)")
    else:
        title = "Tilt sensor vs reference (delay not identified)"
    return FigureSpec((Panel(tuple(lines), title),))


def gyro_drift_figure(analysis) -> FigureSpec:
    """Paper Fig. 4: the integrated gyro drifts away from the reference over the whole log."""
    log = analysis.log
    gyro = analysis.results["gyro"].estimate.theta_deg
    lines = []
    if log.encoder_deg is not None:
        lines.append(_line(log.t_s, log.encoder_deg, "encoder", lw=1.2))
        lines.append(_line(log.t_s, gyro, "gyro", "integrated gyro - encoder (drift)", minus=log.encoder_deg,
                           lw=1.0, ls="--", alpha=0.8))
    lines.append(_line(log.t_s, gyro, "gyro", "integrated gyro", lw=1.0))
    return FigureSpec((Panel(tuple(lines), "Integrated gyro (started from the tilt sensor): bias makes it drift"),))


def _extent(drawn: np.ndarray, full: np.ndarray) -> np.ndarray:
    """``[nanmin, nanmax]`` of ``full``, from its envelope ``drawn`` when that has no NaN.

    An envelope keeps each bucket's min and max, so its extremes are the series' own; a bucket with
    a NaN keeps the NaN instead, and then the full series is reduced.
    """
    src = full if np.isnan(drawn).any() else drawn
    return np.array([np.nanmin(src), np.nanmax(src)])


def _limits(curves, pad: float = 0.08) -> tuple[float, float]:
    lo = min(float(np.nanmin(c)) for c in curves)
    hi = max(float(np.nanmax(c)) for c in curves)
    span = hi - lo if hi > lo else 1.0
    return lo - pad * span, hi + pad * span


def comparison_figure(analysis, methods=None) -> FigureSpec:
    """Paper Figs. 11-13: encoder, tilt, integrated gyro and the estimates; whole log and a zoom.

    Every method that ran is drawn (``methods`` to choose); the zoom window is shaded on the
    overview. Both panels are scaled to the encoder, the tilt sensor and the estimates: the
    integrated gyro, which drifts, is clipped at the panel's edge instead of stretching it.
    """
    log = analysis.log
    methods = [m for m in (methods if methods is not None else fused_methods(analysis)) if m in analysis.results]
    zoom = zoom_window(analysis)
    panels = []
    for sl, title in ((slice(0, log.n_samples), "whole log (shaded: the zoom below)"),
                      (zoom, "zoom where the motion is fastest")):
        t = log.t_s[sl]
        refs = ([("encoder", log.encoder_deg[sl], 1.8)] if log.encoder_deg is not None else []) \
            + [("tilt", log.tilt_deg[sl], 1.0)]
        estimates = [(m, analysis.results[m].estimate.theta_deg[sl], 1.1) for m in methods]
        drawn = {name: _line(t, y, name, lw=lw) for name, y, lw in refs + estimates}
        lo, hi = _limits([_extent(drawn[name].y, y) for name, y, _ in refs + estimates])
        gyro = analysis.results["gyro"].estimate.theta_deg[sl]
        g = _line(t, gyro, "gyro", lw=0.8, alpha=0.7)
        g_lo, g_hi = _extent(g.y, gyro)
        if g_hi > hi or g_lo < lo:
            g = replace(g, label="integrated gyro\n(drifts; clipped)")
        lines = [drawn[name] for name, _, _ in refs] + [g] + [drawn[m] for m in methods]
        spans = (Span(float(log.t_s[zoom.start]), float(log.t_s[zoom.stop - 1]), "0.88", zorder=0),) \
            if sl is not zoom else ()
        panels.append(Panel(tuple(lines), title, xlim=(float(t[0]), float(t[-1])), ylim=(lo, hi), spans=spans))
    return FigureSpec(tuple(panels), panel_height_in=3.6, sharex=False, legend="right", hspace_in=0.3 * 3.6)


def errors_figure(analysis, methods=None) -> FigureSpec:
    """Error against the encoder over time, one panel per method on one common scale, warm-up shaded.

    The common scale is the largest evaluated error of the methods within 5x the lowest RMS (so
    the good ones can be told apart); larger errors (the raw tilt sensor, a still-delayed ``cf``)
    are clipped at the edge and say so in their label, which keeps their RMS and max.

    Raises
    ------
    ValueError
        When the log has no encoder.
    """
    log = analysis.log
    if log.encoder_deg is None:
        raise ValueError("no encoder: error over time is unavailable")
    if methods is None:
        methods = [m for m in analysis.results if m != "gyro"]
    methods = [m for m in methods if m in analysis.results]
    w = analysis.window
    errors = {m: analysis.results[m].errors for m in methods}   # their max is over the window, as the scale
    best = min((errors[m].rms_deg for m in methods if m != "tilt"), default=min(e.rms_deg for e in errors.values()))
    scale_from = [m for m in methods if errors[m].rms_deg <= 5 * best] or methods
    lim = max(errors[m].max_deg for m in scale_from)
    lim = 1.1 * lim if np.isfinite(lim) and lim > 0 else 1.0
    xlim = (float(log.t_s[0]), float(log.t_s[-1]))
    panels = []
    for i, m in enumerate(methods):
        e = errors[m]
        note = f"{m}: RMS {e.rms_deg:.2f} deg, max {e.max_deg:.2f} deg" + (" (clipped)" if e.max_deg > lim else "")
        panels.append(Panel(
            (_line(log.t_s, analysis.results[m].estimate.theta_deg, m, minus=log.encoder_deg, lw=0.8),),
            "Error against the encoder, one scale for all (grey: warm-up, not evaluated)" if i == 0 else None,
            xlabel="time [s]" if i == len(methods) - 1 else None, ylabel="error [deg]", xlim=xlim, ylim=(-lim, lim),
            spans=(Span(0.0, w.start_s, "0.85"),), hlines=(HLine(0.0, "0.5", 0.5),), note=note))
    return FigureSpec(tuple(panels), panel_height_in=1.5, legend="none")


def gyro_bias_figure(analysis, methods=None) -> FigureSpec:
    """The gyro bias each method estimated over time, with the identified bias as a reference line.

    Raises
    ------
    ValueError
        When no method of ``analysis`` estimates a bias.
    """
    log = analysis.log
    names = methods if methods is not None else fused_methods(analysis)
    names = [m for m in names if m in analysis.results and analysis.results[m].estimate.bias_dps is not None]
    if not names:
        raise ValueError("no method with a bias estimate was run")
    w = analysis.window
    lines, curves = [], []
    for m in names:
        b = analysis.results[m].estimate.bias_dps
        lines.append(_line(log.t_s, b, m, lw=1.1))
        seg = b[w.slice]
        curves.append(spread_percentiles(seg) if seg.size else b)  # the start-up transient leaves the panel
    ident = analysis.identification
    bias = getattr(getattr(ident, "gyro", None), "bias_dps", None)
    hlines = ()
    if bias is not None and np.isfinite(bias):
        hlines = (HLine(float(bias), "black", 1.5, "--", f"identified bias\n{bias:.3g} deg/s"),)
        curves.append(np.array([bias]))
    panel = Panel(tuple(lines), "Estimated gyro bias (eq. 1: gyro = rate + bias); grey: warm-up",
                  ylabel="gyro bias [deg/s]", xlim=(float(log.t_s[0]), float(log.t_s[-1])),
                  ylim=_limits(curves, pad=0.25), spans=(Span(0.0, w.start_s, "0.85"),), hlines=hlines)
    return FigureSpec((panel,), legend="right")


def _builders(analysis) -> dict:
    builders = {"delay": delay_figure, "gyro_drift": gyro_drift_figure}
    if analysis.identification is not None and getattr(analysis.identification, "fit", None) is not None:
        builders["bode"] = lambda a: bode_spec(a.identification)
    builders["comparison"] = comparison_figure
    if analysis.log.has_encoder:
        builders["errors"] = errors_figure
    if any(r.estimate.bias_dps is not None for m, r in analysis.results.items() if m not in ("tilt", "gyro")):
        builders["gyro_bias"] = gyro_bias_figure
    return builders


def figure_keys(analysis) -> list[str]:
    """The report's figures of ``analysis``, in the order ``report.md`` shows them.

    ``bode`` only with a Bode fit, ``errors`` only with an encoder, ``gyro_bias`` only when a method
    estimated a bias.
    """
    return list(_builders(analysis))


def figure_specs(analysis, keys=None) -> dict[str, object]:
    """What each of the figures ``keys`` (default :func:`figure_keys`) of ``analysis`` draws, by key.

    A :class:`FigureSpec` per time figure, a :class:`~tiltlog.render.bode_data.BodeSpec` for ``bode``. Of an analysis whose references alone have run, ask for :data:`EARLY_FIGURES` only.
    """
    builders = _builders(analysis)
    return {k: build(analysis) for k, build in builders.items() if keys is None or k in keys}
