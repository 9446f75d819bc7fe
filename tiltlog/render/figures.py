"""The report's figures, in the spirit of the paper's Figs. 3, 4, 11-13, plus error over time.

Each function takes a :class:`~tiltlog.analysis.LogAnalysis` (and an optional ``ax``), draws,
and returns the figure; nothing here computes an estimate. Long logs are drawn as min/max
envelopes (so peaks survive decimation) or zoomed where the interesting part is.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from tiltlog.methods import REGISTRY

__all__ = ["plot_delay", "plot_gyro_drift", "plot_comparison", "plot_errors", "plot_gyro_bias", "envelope",
           "zoom_window", "delay_window", "fused_methods"]

#: Points per drawn line at most (min/max envelope beyond).
MAX_POINTS = 4000

_COLORS = {"encoder": "black", **{name: m.colour for name, m in REGISTRY.items()}}


def envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Decimate ``(t, y)`` to at most ``max_points`` keeping each bucket's min and max (in time order)."""
    n = y.size
    if n <= max_points:
        return t, y
    b = max(1, int(np.ceil(2 * n / max_points)))
    m = n - n % b
    yb = y[:m].reshape(-1, b)
    tb = t[:m].reshape(-1, b)
    imin = yb.argmin(axis=1)
    imax = yb.argmax(axis=1)
    rows = np.arange(yb.shape[0])
    first = np.minimum(imin, imax)
    second = np.maximum(imin, imax)
    tt = np.column_stack([tb[rows, first], tb[rows, second]]).ravel()
    yy = np.column_stack([yb[rows, first], yb[rows, second]]).ravel()
    return tt, yy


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
    # The largest change over ~1 s (a moving mean of |rate| by differences): one noisy sample does not decide.
    k = max(1, min(int(fs), seg.size - 1))
    c = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(seg)))])
    centre = (w.start if seg is not ref else 0) + int(np.argmax(c[k:] - c[:-k])) + k // 2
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
    from scipy.ndimage import maximum_filter1d, minimum_filter1d

    moved = log.tilt_deg[lo + lag : hi + lag]       # on the reference's time
    k = max(1, min(int(fs), moved.size))
    reach = maximum_filter1d(moved, k) - minimum_filter1d(moved, k)
    centre = lo + int(np.argmax(reach))
    start = int(np.clip(centre - span // 2, 0, n - span))
    return slice(start, start + span)


def _line(ax, t, y, name, **kw):
    tt, yy = envelope(t, y)
    return ax.plot(tt, yy, label=name, color=_COLORS.get(name), lw=kw.pop("lw", 1.0), **kw)[0]


def _new_fig(nrows: int = 1, height: float = 4.0, sharex: bool = True) -> tuple[Figure, list]:
    # Fixed margins in inches: constrained layout costs ~0.4 s a figure and these layouts are simple.
    total = height * nrows + 0.9
    fig = Figure(figsize=(10, total))
    axes = fig.subplots(nrows, 1, sharex=sharex, squeeze=False)[:, 0]
    fig.subplots_adjust(left=0.075, right=0.985, top=1 - 0.4 / total, bottom=0.5 / total,
                        hspace=(0.55 if not sharex else 0.25) / height)
    return fig, list(axes)


def _angle_over_time(fig: Figure, ax, own: bool) -> Figure:
    """Finish an angle-over-time axes: labels, grid, the legend under it; ``fig``."""
    ax.set_xlabel("time [s]")
    ax.set_ylabel("angle [deg]")
    ax.grid(True, alpha=0.3)
    _legend_below(fig, ax, own)
    return fig


def _legend_below(fig, ax, own: bool, ncol: int = 3) -> None:
    """The legend under the axes, over no data: on our own one-axes layout the figure grows to hold it."""
    if not own:
        ax.legend(loc="best", fontsize="small")
        return
    rows = -(-len(ax.get_legend_handles_labels()[1]) // ncol)
    extra = 0.25 + 0.22 * rows                        # inches: the row(s) of the legend, below the time label
    w, h = fig.get_size_inches()
    fig.set_size_inches(w, h + extra)
    fig.subplots_adjust(top=1 - 0.4 / (h + extra), bottom=(0.5 + extra) / (h + extra))
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", bbox_to_anchor=(0.5, 0.02), ncol=ncol,
               fontsize="small", frameon=False)


def _title(ax, text: str, own: bool) -> None:
    # On our own layouts (nothing above the axes) the title goes where matplotlib would put it, y = 1,
    # given: found automatically it costs measuring every tick label (0.1 s a figure).
    ax.set_title(text, y=1.0 if own else None)


def plot_delay(analysis, ax=None) -> Figure:
    """Paper Fig. 3: encoder and raw tilt sensor, zoomed where the sensor moves most, the group delay annotated."""
    log = analysis.log
    own = ax is None
    fig, (ax,) = _new_fig() if ax is None else (ax.figure, [ax])
    sl = delay_window(analysis)
    t = log.t_s[sl]
    if log.encoder_deg is not None:
        _line(ax, t, log.encoder_deg[sl], "encoder", lw=1.5)
    else:
        _line(ax, t, analysis.results["gyro"].estimate.theta_deg[sl], "gyro", lw=1.2)
    _line(ax, t, log.tilt_deg[sl], "tilt", lw=1.2)
    ident = analysis.identified
    if ident is not None:
        # The same tilt moved back by the group delay: if it lies on the reference, the delay is right.
        n = ident.group_delay_samples(log.sample_rate_hz)
        if 0 < n < log.n_samples:
            idx = np.arange(sl.start, sl.stop)
            ok = idx + n < log.n_samples
            ax.plot(t[ok], log.tilt_deg[idx[ok] + n], color=_COLORS["tilt"], lw=1.0, ls="--", alpha=0.7,
                    label=f"tilt moved back by the group delay ({1e3 * ident.group_delay_s:.0f} ms)")
        _title(
            ax,
            f"Tilt sensor vs reference: pure delay {1e3 * ident.delay_s:.0f} ms, "
            f"group delay {1e3 * ident.group_delay_s:.0f} ms "
            f"({ident.group_delay_samples(log.sample_rate_hz)} samples at {log.sample_rate_hz:g} Hz)",
            own,
        )
    else:
        _title(ax, "Tilt sensor vs reference (delay not identified)", own)
    return _angle_over_time(fig, ax, own)


def plot_gyro_drift(analysis, ax=None) -> Figure:
    """Paper Fig. 4: the integrated gyro drifts away from the reference over the whole log."""
    log = analysis.log
    own = ax is None
    fig, (ax,) = _new_fig() if ax is None else (ax.figure, [ax])
    gyro = analysis.results["gyro"].estimate.theta_deg
    if log.encoder_deg is not None:
        _line(ax, log.t_s, log.encoder_deg, "encoder", lw=1.2)
        _line(ax, log.t_s, gyro - log.encoder_deg, "gyro", lw=1.0, ls="--", alpha=0.8)
        ax.lines[-1].set_label("integrated gyro - encoder (drift)")
    _line(ax, log.t_s, gyro, "gyro", lw=1.0)
    ax.lines[-1].set_label("integrated gyro")
    _title(ax, "Integrated gyro (started from the tilt sensor): bias makes it drift", own)
    return _angle_over_time(fig, ax, own)


def fused_methods(analysis) -> list[str]:
    """The methods of ``analysis`` other than the "before" references (those ``--methods`` chose)."""
    return [m for m in analysis.results if REGISTRY[m].fused]


def _limits(curves, pad: float = 0.08) -> tuple[float, float]:
    lo = min(float(np.nanmin(c)) for c in curves)
    hi = max(float(np.nanmax(c)) for c in curves)
    span = hi - lo if hi > lo else 1.0
    return lo - pad * span, hi + pad * span


def plot_comparison(analysis, methods=None, ax=None) -> Figure:
    """Paper Figs. 11-13: encoder, tilt, integrated gyro and the estimates; whole log and a zoom.

    Every method that ran is drawn (``methods`` to choose); the zoom window is shaded on the
    overview. Both panels are scaled to the encoder, the tilt sensor and the estimates: the
    integrated gyro, which drifts, is clipped at the panel's edge instead of stretching it.
    """
    log = analysis.log
    methods = [m for m in (methods if methods is not None else fused_methods(analysis)) if m in analysis.results]
    own = ax is None
    if ax is None:
        fig, axes = _new_fig(2, height=3.6, sharex=False)
        # room for the time label between the panels and for the legend right of them (it covers no data)
        fig.subplots_adjust(right=0.8, hspace=0.3)
    else:
        fig, axes = ax.figure, [ax]
    zoom = zoom_window(analysis)
    views = [slice(0, log.n_samples), zoom][: len(axes)]
    titles = ["whole log (shaded: the zoom below)", "zoom where the motion is fastest"]
    for a, sl, title in zip(axes, views, titles):
        t = log.t_s[sl]
        scaled = []
        if log.encoder_deg is not None:
            _line(a, t, log.encoder_deg[sl], "encoder", lw=1.8)
            scaled.append(log.encoder_deg[sl])
        _line(a, t, log.tilt_deg[sl], "tilt", lw=1.0)
        scaled.append(log.tilt_deg[sl])
        gyro = analysis.results["gyro"].estimate.theta_deg[sl]
        _line(a, t, gyro, "gyro", lw=0.8, alpha=0.7)
        for m in methods:
            y = analysis.results[m].estimate.theta_deg[sl]
            _line(a, t, y, m, lw=1.1)
            scaled.append(y)
        lo, hi = _limits(scaled)
        a.set_ylim(lo, hi)
        if float(np.nanmax(gyro)) > hi or float(np.nanmin(gyro)) < lo:
            a.lines[2 if log.encoder_deg is not None else 1].set_label("integrated gyro\n(drifts; clipped)")
        if sl is not zoom and len(axes) > 1:
            a.axvspan(log.t_s[zoom.start], log.t_s[zoom.stop - 1], color="0.88", lw=0, zorder=0)
        a.set_xlim(t[0], t[-1])
        _title(a, title, own)
        a.set_ylabel("angle [deg]")
        a.set_xlabel("time [s]")
        a.grid(True, alpha=0.3)
    if own:
        axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)
    else:
        axes[0].legend(loc="best", fontsize="small")
    return fig


def plot_errors(analysis, methods=None, ax=None) -> Figure:
    """Error against the encoder over time, one panel per method on one common scale, warm-up shaded.

    The common scale is the largest evaluated error of the methods within 5x the lowest RMS (so
    the good ones can be told apart); larger errors (the raw tilt sensor, a still-delayed ``cf``)
    are clipped at the edge and say so in their label, which keeps their RMS and max.
    """
    log = analysis.log
    if log.encoder_deg is None:
        raise ValueError("no encoder: error over time is unavailable")
    if methods is None:
        methods = [m for m in analysis.results if m != "gyro"]
    methods = [m for m in methods if m in analysis.results]
    fig, axes = _new_fig(len(methods), height=1.5)
    w = analysis.window
    errs = {m: analysis.results[m].estimate.theta_deg - log.encoder_deg for m in methods}
    rms = {m: analysis.results[m].errors.rms_deg for m in methods}
    best = min((rms[m] for m in methods if m != "tilt"), default=min(rms.values()))
    scale_from = [m for m in methods if rms[m] <= 5 * best] or methods
    lim = max(float(np.nanmax(np.abs(errs[m][w.slice]))) for m in scale_from)
    lim = 1.1 * lim if np.isfinite(lim) and lim > 0 else 1.0
    for a, m in zip(axes, methods):
        _line(a, log.t_s, errs[m], m, lw=0.8)
        e = analysis.results[m].errors
        clipped = float(np.nanmax(np.abs(errs[m][w.slice]))) > lim
        a.text(
            0.995, 0.93, f"{m}: RMS {e.rms_deg:.2f} deg, max {e.max_deg:.2f} deg" + (" (clipped)" if clipped else ""),
            transform=a.transAxes, ha="right", va="top", fontsize="small",
            bbox={"facecolor": "white", "alpha": 0.8, "lw": 0},
        )
        a.axvspan(0, w.start_s, color="0.85", lw=0)
        a.axhline(0, color="0.5", lw=0.5)
        a.grid(True, alpha=0.3)
        a.set_ylabel("error [deg]")
        a.set_ylim(-lim, lim)
        a.set_xlim(log.t_s[0], log.t_s[-1])
    _title(axes[0], "Error against the encoder, one scale for all (grey: warm-up, not evaluated)", True)
    axes[-1].set_xlabel("time [s]")
    return fig


def plot_gyro_bias(analysis, methods=None, ax=None) -> Figure:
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
    own = ax is None
    fig, (ax,) = _new_fig() if ax is None else (ax.figure, [ax])
    w = analysis.window
    curves = []
    for m in names:
        b = analysis.results[m].estimate.bias_dps
        _line(ax, log.t_s, b, m, lw=1.1)
        seg = b[w.slice]
        curves.append(np.percentile(seg, [2, 98]) if seg.size else b)  # the start-up transient leaves the panel
    ident = analysis.identification
    bias = getattr(getattr(ident, "gyro", None), "bias_dps", None)
    if bias is not None and np.isfinite(bias):
        ax.axhline(bias, color="black", lw=1.5, ls="--", label=f"identified bias\n{bias:.3g} deg/s")
        curves.append(np.array([bias]))
    lo, hi = _limits(curves, pad=0.25)
    ax.set_ylim(lo, hi)
    ax.axvspan(0, w.start_s, color="0.85", lw=0)
    ax.set_xlim(log.t_s[0], log.t_s[-1])
    _title(ax, "Estimated gyro bias (eq. 1: gyro = rate + bias); grey: warm-up", own)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("gyro bias [deg/s]")
    ax.grid(True, alpha=0.3)
    if own:
        fig.subplots_adjust(right=0.8)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)
    else:
        ax.legend(loc="best", fontsize="small")
    return fig


def _shown_methods(analysis) -> list[str]:
    return fused_methods(analysis)
