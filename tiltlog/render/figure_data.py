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
from tiltlog.metrics import startup_transient
from tiltlog.render.bode_data import bode_spec
from tiltlog.render.envelope import envelope, largest_change_start, largest_range_start, spread_percentiles
from tiltlog.render.words import ENCODER_STYLE, TILT_STYLE, method_style, rate_text

__all__ = ["Line", "Span", "HLine", "Panel", "FigureSpec", "delay_figure", "gyro_drift_figure",
           "comparison_figure", "errors_figure", "gyro_bias_figure", "figure_keys", "figure_specs", "zoom_window",
           "delay_window", "fused_methods", "best_methods", "line_styles", "check_banner", "EARLY_FIGURES",
           "COMMON_SCALE_FACTOR"]

_COLORS = {"encoder": "black", **{name: m.colour for name, m in REGISTRY.items()}}

#: Methods whose RMS error is within this factor of the best share the errors figure's common scale.
COMMON_SCALE_FACTOR = 3.0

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
    legend: bool = False        # a small legend of its own (small multiples), best place


@dataclass(frozen=True, eq=False)
class FigureSpec:
    """A figure of stacked panels.

    ``legend``: ``"below"`` (the first panel's legend under the figure, which grows to hold it),
    ``"right"`` (right of the first panel, in a margin) or ``"none"``. ``hspace_in``: the gap
    between panels in inches (None: the layout's default). ``small``: small multiples under the
    panels, ``small_cols`` a row, ``small_height_in`` high. ``banner``: a warning across the top
    (a channel check failed: nothing drawn here can be trusted as it stands).
    """

    panels: tuple[Panel, ...]
    panel_height_in: float = 4.0
    sharex: bool = True
    legend: str = "below"
    hspace_in: float | None = None
    small: tuple[Panel, ...] = ()
    small_cols: int = 3
    small_height_in: float = 2.2
    banner: str | None = None
    top_in: float = 0.4         # the margin above the first panel (its title), inches


def _line(t: np.ndarray, y: np.ndarray, name: str, label: str | None = None, minus: np.ndarray | None = None,
          style=None, **look) -> Line:
    tt, yy = envelope(t, y, minus=minus)
    if style is not None:
        look = {"lw": style.lw, "ls": style.ls, **look}
        return Line(tt, yy, name if label is None else label, style.color, **look)
    return Line(tt, yy, name if label is None else label, _COLORS.get(name), **look)


def check_banner(analysis) -> str | None:
    """The warning every figure of ``analysis`` carries when a channel check failed (None: none did).

    A blocking finding (the gyro's sign or unit, swapped channels, a tilt in the wrong unit: no fused
    result can be trusted while it holds) and a channel that carries no signal.
    """
    from tiltlog.io.sanity import channel_problems

    from tiltlog.findings import blocking

    problems = list(channel_problems(analysis.log).values())
    problems += [f.text for f in blocking(getattr(analysis, "findings", ()))]  # the gyro's sign / unit, swaps
    if not problems:
        return None
    text = "; ".join(dict.fromkeys(problems))
    if len(text) > 190:
        text = text[:187].rstrip() + "..."
    return "CHANNEL CHECK FAILED -- " + text


def best_methods(analysis, methods=None, k: int = 3) -> list[str]:
    """The two or three methods the comparison shows: the recommended one, then the lowest RMS errors.

    The third only when its RMS is within :data:`COMMON_SCALE_FACTOR` of the best (else two). Without
    an encoder (no errors): the recommended one and the next in the registry's order.
    """
    names = [m for m in (methods if methods is not None else fused_methods(analysis)) if m in analysis.results]
    res = analysis.results

    def rms(m):
        e = res[m].errors
        return e.rms_deg if e is not None and np.isfinite(e.rms_deg) else np.inf

    ranked = sorted(names, key=rms) if analysis.log.has_encoder else list(names)
    rec = getattr(analysis, "recommended", "")
    if rec in ranked:
        ranked.remove(rec)
        ranked.insert(0, rec)
    out = ranked[:2]
    if len(ranked) > 2 and k > 2:
        best = min((rms(m) for m in out), default=np.inf)
        if not analysis.log.has_encoder or rms(ranked[2]) <= COMMON_SCALE_FACTOR * best:
            out.append(ranked[2])
    return out


def line_styles(analysis, methods=None) -> dict[str, object]:
    """Each drawn series' :class:`~tiltlog.render.words.Style` in this analysis's figures: the encoder, the
    tilt, every method in its own hue and dash pattern (:func:`~tiltlog.render.words.method_style`; the
    same in every figure and every log), the best ones (:func:`best_methods`) wider."""
    best = set(best_methods(analysis, methods))
    out = {"encoder": ENCODER_STYLE, "tilt": TILT_STYLE}
    for name, m in REGISTRY.items():
        if name not in out:
            out[name] = method_style(name, m.colour, name in best)
    return out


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
    span = max(int(span_s * fs), 2)  # a log slower than 1 sample in the window still shows two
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
    span = max(int((float(np.clip(10 * gd, 4.0, 12.0)) if span_s is None else span_s) * fs), 2)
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
                 f"({ident.group_delay_samples(log.sample_rate_hz)} samples at {rate_text(log.sample_rate_hz)})")
    else:
        title = "Tilt sensor vs reference (delay not identified)"
    return FigureSpec((Panel(tuple(lines), title),), banner=check_banner(analysis))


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
    return FigureSpec((Panel(tuple(lines), "Integrated gyro (started from the tilt sensor): bias makes it drift"),),
                      banner=check_banner(analysis))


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
    """Paper Figs. 11-13: encoder, raw tilt and the best two or three methods; whole log, a zoom, the rest apart.

    The best methods (:func:`best_methods`) are drawn each in its own hue and dash pattern (apart in
    grey-scale and for colour-blind readers) over the whole log and in a zoom where
    the motion is fastest (shaded on the overview); every other method that ran (``methods`` to
    choose) gets a small panel of its own in the same zoom, against the encoder. The panels are
    scaled to the encoder, the tilt sensor and the estimates they draw. The integrated gyro has its
    own figure (``gyro_drift``).
    """
    log = analysis.log
    methods = [m for m in (methods if methods is not None else fused_methods(analysis)) if m in analysis.results]
    best = best_methods(analysis, methods)
    styles = line_styles(analysis, methods)
    rest = [m for m in methods if m not in best]
    zoom = zoom_window(analysis)
    res = analysis.results

    def label(m):
        e = res[m].errors
        return f"{m} (RMS {e.rms_deg:.2f} deg)" if e is not None and np.isfinite(e.rms_deg) else m

    def refs(sl):
        out = [("encoder", log.encoder_deg[sl])] if log.encoder_deg is not None else []
        return out + [("tilt", log.tilt_deg[sl])]

    panels = []
    for sl, title in ((slice(0, log.n_samples), "whole log (shaded: the zoom below)"),
                      (zoom, "zoom where the motion is fastest")):
        t = log.t_s[sl]
        series = refs(sl) + [(m, res[m].estimate.theta_deg[sl]) for m in best]
        lines = [_line(t, y, name, label=name if name in ("encoder", "tilt") else label(name), style=styles[name])
                 for name, y in series]
        lo, hi = _limits([_extent(line.y, y) for line, (_, y) in zip(lines, series)])
        spans = (Span(float(log.t_s[zoom.start]), float(log.t_s[zoom.stop - 1]), "0.88", zorder=0),) \
            if sl is not zoom else ()
        panels.append(Panel(tuple(lines), title, xlim=(float(t[0]), float(t[-1])), ylim=(lo, hi), spans=spans))
    small = []
    t = log.t_s[zoom]
    for m in rest:
        series = ([("encoder", log.encoder_deg[zoom])] if log.encoder_deg is not None else []) \
            + [(m, res[m].estimate.theta_deg[zoom])]
        lines = [_line(t, y, name, style=styles[name] if name != "encoder" else None, lw=1.2 if name == "encoder" else 1.1)
                 for name, y in series]
        lo, hi = _limits([_extent(line.y, y) for line, (_, y) in zip(lines, series)])
        small.append(Panel(tuple(lines), label(m), xlabel="time [s]", ylabel="angle [deg]",
                           xlim=(float(t[0]), float(t[-1])), ylim=(lo, hi)))
    return FigureSpec(tuple(panels), panel_height_in=3.6, sharex=False, legend="right", hspace_in=0.3 * 3.6,
                      small=tuple(small), banner=check_banner(analysis))


def errors_figure(analysis, methods=None) -> FigureSpec:
    """Error against the encoder over time, one panel per method, each on a scale that shows its error.

    The methods whose RMS error is within :data:`COMMON_SCALE_FACTOR` of the lowest share one
    common scale (their largest evaluated error), so they can be told apart; every other method
    (the raw tilt sensor, a still-delayed ``cf``) is drawn on its own scale, said in its label --
    no panel is a bar of clipped lines. The warm-up (not evaluated) is shaded grey; a start-up
    transient (the first 10 % of the evaluation window holding more than half a method's squared
    error, :func:`~tiltlog.metrics.startup_transient`) is shaded orange and named in the panel.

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
    styles = line_styles(analysis)
    errors = {m: analysis.results[m].errors for m in methods}   # their max is over the window, as the scale
    finite = [errors[m].rms_deg for m in methods if np.isfinite(errors[m].rms_deg)]
    best = min(finite, default=np.nan)
    common = [m for m in methods if np.isfinite(errors[m].rms_deg) and errors[m].rms_deg <= COMMON_SCALE_FACTOR * best]

    def limit(ms):
        lim = max((errors[m].max_deg for m in ms if np.isfinite(errors[m].max_deg)), default=np.nan)
        return 1.1 * lim if np.isfinite(lim) and lim > 0 else 1.0

    lim_common = limit(common)
    xlim = (float(log.t_s[0]), float(log.t_s[-1]))
    panels = []
    for i, m in enumerate(methods):
        e = errors[m]
        own = m not in common
        lim = limit([m]) if own else lim_common
        note = f"{m}: RMS {e.rms_deg:.2f} deg, max {e.max_deg:.2f} deg"
        spans = [Span(0.0, w.start_s, "0.85")]
        tr = startup_transient(analysis.results[m].estimate.theta_deg, log.encoder_deg, w, 1.0 / log.sample_rate_hz)
        if tr is not None:
            spans.append(Span(tr.start_s, tr.end_s, "#f6d3a8"))
            note += (f"\nstart-up transient: {100 * tr.fraction:.0f} % of its squared error "
                     f"in {tr.start_s:.1f}-{tr.end_s:.1f} s (RMS after it {tr.rms_after_deg:.2f} deg)")
        if own:
            note += f"\nits own scale (+-{lim:.3g} deg; common scale +-{lim_common:.3g} deg)"
        st = styles.get(m)
        panels.append(Panel(
            (_line(log.t_s, analysis.results[m].estimate.theta_deg, m, minus=log.encoder_deg,
                   style=None if st is None else type(st)(st.color, "-", 0.9)),),
            (f"Error against the encoder: one scale for the methods within {COMMON_SCALE_FACTOR:g}x the lowest RMS, "
             "the others their own\n(grey: warm-up, not evaluated; orange: start-up transient)") if i == 0 else None,
            xlabel="time [s]" if i == len(methods) - 1 else None,
            ylabel="error [deg]", xlim=xlim, ylim=(-lim, lim),
            spans=tuple(spans), hlines=(HLine(0.0, "0.5", 0.5),), note=note))
    return FigureSpec(tuple(panels), panel_height_in=1.5, legend="none", banner=check_banner(analysis),
                      top_in=0.6)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """True when two bias estimates are one curve (e.g. ``mkf`` and ``kf`` at N = 0)."""
    return a.shape == b.shape and bool(np.allclose(a, b, rtol=1e-9, atol=1e-9, equal_nan=True))


def gyro_bias_figure(analysis, methods=None) -> FigureSpec:
    """The gyro bias each method estimated over time, with the identified bias as a reference line.

    Each curve in its method's style (the best methods' dash patterns, so one on top of another
    still shows); methods whose estimates are one curve are drawn once, labelled together
    ("kf = mkf (identical)").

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
    styles = line_styles(analysis)
    w = analysis.window
    groups: list[list[str]] = []
    for m in names:
        b = analysis.results[m].estimate.bias_dps
        for g in groups:
            if _same(analysis.results[g[0]].estimate.bias_dps, b):
                g.append(m)
                break
        else:
            groups.append([m])
    lines, curves = [], []
    for g in groups:
        b = analysis.results[g[0]].estimate.bias_dps
        label = " = ".join(g) + (" (identical)" if len(g) > 1 else "")
        lines.append(_line(log.t_s, b, g[0], label=label, style=styles.get(g[0])))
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
    return FigureSpec((panel,), legend="right", banner=check_banner(analysis))


def _builders(analysis) -> dict:
    builders = {"delay": delay_figure, "gyro_drift": gyro_drift_figure}
    if analysis.identification is not None and getattr(analysis.identification, "fit", None) is not None:
        builders["bode"] = lambda a: bode_spec(a.identification, banner=check_banner(a))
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
