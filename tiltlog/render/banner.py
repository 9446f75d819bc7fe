"""A channel check's failure across the top of a drawn figure (every report figure carries it; see
:func:`tiltlog.render.figure_data.check_banner`). Apart, so that the time figures and the Bode figure share it."""

from __future__ import annotations

__all__ = ["banner"]


def banner(fig, text: str) -> None:
    """A channel check's failure across the top of ``fig``, over a light red band (the figure grows to hold it)."""
    w, h = fig.get_size_inches()
    extra = 0.42
    fig.set_size_inches(w, h + extra)
    for ax in fig.axes:                      # keep every axes where it was, in inches from the bottom
        x0, y0, x1, y1 = ax.get_position().extents
        ax.set_position([x0, y0 * h / (h + extra), x1 - x0, (y1 - y0) * h / (h + extra)])
    fig.text(0.5, 1 - 0.2 / (h + extra), text, ha="center", va="center", fontsize="small", color="#7a0000",
             wrap=True, bbox={"facecolor": "#ffd9d9", "edgecolor": "#b00000", "lw": 1.0, "boxstyle": "round,pad=0.4"})
