"""The report's figures, in the spirit of the paper's Figs. 3, 4, 11-13, plus error over time: the drawing.

What a figure shows is computed by :mod:`tiltlog.render.figure_data` (a :class:`FigureSpec`: decimated
lines, limits, labels); :func:`draw` turns a spec into a matplotlib figure and does nothing else, so
a spec can be drawn in another process. ``plot_*(analysis)`` do both, here. Agg-safe: no pyplot.
"""

from __future__ import annotations

from matplotlib.figure import Figure

from tiltlog.render.banner import banner

from tiltlog.render.figure_data import (FigureSpec, Panel, comparison_figure, delay_figure, errors_figure,
                                        gyro_bias_figure, gyro_drift_figure)

__all__ = ["draw", "draw_figure", "banner", "plot_delay", "plot_gyro_drift", "plot_comparison", "plot_errors",
           "plot_gyro_bias"]


def _new_fig(nrows: int = 1, height: float = 4.0, sharex: bool = True, top_in: float = 0.4) -> tuple[Figure, list]:
    # Fixed margins in inches: constrained layout costs ~0.4 s a figure and these layouts are simple.
    total = height * nrows + 0.5 + top_in
    fig = Figure(figsize=(10, total))
    axes = fig.subplots(nrows, 1, sharex=sharex, squeeze=False)[:, 0]
    fig.subplots_adjust(left=0.075, right=0.985, top=1 - top_in / total, bottom=0.5 / total,
                        hspace=(0.55 if not sharex else 0.25) / height)
    return fig, list(axes)


def _legend_below(fig, ax, own: bool, ncol: int = 3) -> None:
    """The legend under the axes, over no data: on our own one-axes layout the figure grows to hold it."""
    if not own:
        ax.legend(loc="best", fontsize="small")
        return
    rows = -(-len(ax.get_legend_handles_labels()[1]) // ncol)
    extra = 0.25 + 0.22 * rows                        # inches: the row(s) of the legend, below the time label
    w, h = fig.get_size_inches()
    fig.set_size_inches(w, h + extra)
    top_in = (1 - fig.subplotpars.top) * h
    fig.subplots_adjust(top=1 - top_in / (h + extra), bottom=(0.5 + extra) / (h + extra))
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", bbox_to_anchor=(0.5, 0.02), ncol=ncol,
               fontsize="small", frameon=False)


def _title(ax, text: str, own: bool) -> None:
    # On our own layouts (nothing above the axes) the title goes where matplotlib would put it, y = 1,
    # given: found automatically it costs measuring every tick label (0.1 s a figure).
    ax.set_title(text, y=1.0 if own else None)


def _draw_panel(ax, panel: Panel, own: bool) -> None:
    for line in panel.lines:
        ax.plot(line.t_s, line.y, label=line.label, color=line.color, lw=line.lw, ls=line.ls, alpha=line.alpha)
    for h in panel.hlines:
        ax.axhline(h.y, color=h.color, lw=h.lw, ls=h.ls, **({} if h.label is None else {"label": h.label}))
    for s in panel.spans:
        ax.axvspan(s.x0_s, s.x1_s, color=s.color, lw=0, zorder=s.zorder)
    if panel.note is not None:
        ax.text(0.995, 0.93, panel.note, transform=ax.transAxes, ha="right", va="top", fontsize="small",
                bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
    if panel.legend:
        ax.legend(loc="best", fontsize="x-small", frameon=False)
    if panel.ylim is not None:
        ax.set_ylim(*panel.ylim)
    if panel.xlim is not None:
        ax.set_xlim(*panel.xlim)
    if panel.title is not None:
        _title(ax, panel.title, own)
    ax.set_ylabel(panel.ylabel)
    if panel.xlabel is not None:
        ax.set_xlabel(panel.xlabel)
    ax.grid(True, alpha=0.3)


def _with_small(spec: FigureSpec) -> tuple[Figure, list, list]:
    """The layout of a figure with small multiples: the stacked panels, then rows of ``small_cols``."""
    rows = -(-len(spec.small) // spec.small_cols)
    top_in, bottom_in, gap_in = 0.4, 0.5, spec.hspace_in if spec.hspace_in is not None else 0.55
    main_h = spec.panel_height_in * len(spec.panels) + gap_in * (len(spec.panels) - 1)
    small_h = spec.small_height_in * rows + 0.75 * (rows - 1)
    total = top_in + main_h + 0.75 + small_h + bottom_in
    fig = Figure(figsize=(10, total))
    right = 0.8 if spec.legend == "right" else 0.985
    gs_main = fig.add_gridspec(len(spec.panels), 1, left=0.075, right=right, top=1 - top_in / total,
                               bottom=(bottom_in + small_h + 0.75) / total, hspace=gap_in / spec.panel_height_in)
    gs_small = fig.add_gridspec(rows, spec.small_cols, left=0.075, right=right, top=(bottom_in + small_h) / total,
                                bottom=bottom_in / total, hspace=0.75 / spec.small_height_in, wspace=0.3)
    axes = [fig.add_subplot(gs_main[i, 0]) for i in range(len(spec.panels))]
    small = [fig.add_subplot(gs_small[i // spec.small_cols, i % spec.small_cols]) for i in range(len(spec.small))]
    return fig, axes, small


def draw(spec: FigureSpec, ax=None) -> Figure:
    """The matplotlib figure of ``spec``; into ``ax`` (its first panel only) when given.

    Into ``ax`` the legend goes where it covers least (``loc="best"``); on the figure's own layout
    it goes where ``spec.legend`` says, outside the data. Small multiples (``spec.small``) and the
    banner (``spec.banner``) only on the figure's own layout.
    """
    own = ax is None
    small_axes: list = []
    if own and spec.small:
        fig, axes, small_axes = _with_small(spec)
        panels = spec.panels
    elif own:
        fig, axes = _new_fig(len(spec.panels), spec.panel_height_in, spec.sharex, spec.top_in)
        if spec.hspace_in is not None:
            fig.subplots_adjust(hspace=spec.hspace_in / spec.panel_height_in)
        if spec.legend == "right":
            fig.subplots_adjust(right=0.8)      # the legend's margin: it covers no data
        panels = spec.panels
    else:
        fig, axes, panels = ax.figure, [ax], spec.panels[:1]
    for a, panel in zip(axes, panels):
        _draw_panel(a, panel, own)
    for a, panel in zip(small_axes, spec.small):
        _draw_panel(a, panel, own)
        a.set_title(panel.title, fontsize="small", y=1.0)
        a.tick_params(labelsize="x-small")
        a.set_xlabel(panel.xlabel or "", fontsize="x-small")
        a.set_ylabel(panel.ylabel, fontsize="x-small")
    if spec.legend == "below":
        _legend_below(fig, axes[0], own)
    elif spec.legend == "right":
        if own:
            axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)
        else:
            axes[0].legend(loc="best", fontsize="small")
    if own and spec.banner:
        banner(fig, spec.banner)
    return fig


def draw_figure(key: str, data) -> Figure:
    """Figure ``key`` of :func:`tiltlog.render.figure_data.figure_specs`: its spec drawn."""
    if key == "bode":
        from tiltlog.render.bode_plot import draw_bode

        return draw_bode(data)
    return draw(data)


def plot_delay(analysis, ax=None) -> Figure:
    """Paper Fig. 3 (see :func:`tiltlog.render.figure_data.delay_figure`), drawn."""
    return draw(delay_figure(analysis), ax)


def plot_gyro_drift(analysis, ax=None) -> Figure:
    """Paper Fig. 4 (see :func:`tiltlog.render.figure_data.gyro_drift_figure`), drawn."""
    return draw(gyro_drift_figure(analysis), ax)


def plot_comparison(analysis, methods=None, ax=None) -> Figure:
    """Paper Figs. 11-13 (see :func:`tiltlog.render.figure_data.comparison_figure`), drawn."""
    return draw(comparison_figure(analysis, methods), ax)


def plot_errors(analysis, methods=None, ax=None) -> Figure:
    """Error over time, one panel per method (see :func:`tiltlog.render.figure_data.errors_figure`), drawn.

    Always on its own figure: ``ax`` is accepted for the common signature and not used.
    """
    return draw(errors_figure(analysis, methods))


def plot_gyro_bias(analysis, methods=None, ax=None) -> Figure:
    """The estimated gyro bias over time (see :func:`tiltlog.render.figure_data.gyro_bias_figure`), drawn."""
    return draw(gyro_bias_figure(analysis, methods), ax)
