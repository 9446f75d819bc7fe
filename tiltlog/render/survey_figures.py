"""The survey's figure: each judged figure over the population, one row of panels each.

Left (wide): every log's value with its 90 % interval, sorted by value, the family's band shaded,
the out-of-family units in red and named. Right: the distribution (a histogram on the same axis).
matplotlib's object API only (no pyplot): safe in any backend, in any process.
"""

from __future__ import annotations

import math
import os

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_survey", "MAX_NAMED"]

#: At most this many out-of-family units are named on one panel (all are in survey.md).
MAX_NAMED = 8


def _num(x) -> float:
    return math.nan if x is None else float(x)


def plot_survey(result) -> Figure | None:
    """The figure of a :class:`~tiltlog.population.run.SurveyResult` (None: no figure has a value)."""
    summaries = [s for s in result.summaries if s.n > 0]
    if not summaries:
        return None
    rows = [r for r in result.rows if not r.error]
    flagged = {(o.log, o.figure.column) for o in result.outliers}
    height_in = 2.3 * len(summaries) + 0.9
    fig = Figure(figsize=(11, height_in))
    grid = fig.add_gridspec(len(summaries), 2, width_ratios=(5, 1), wspace=0.04, hspace=0.55,
                            top=1 - 0.55 / height_in, bottom=0.5 / height_in, left=0.07, right=0.98)
    for i, s in enumerate(summaries):
        f = s.figure
        ax = fig.add_subplot(grid[i, 0])
        hx = fig.add_subplot(grid[i, 1], sharey=ax)
        vals = np.array([_num(getattr(r, f.column)) for r in rows])
        keep = np.isfinite(vals)
        idx = np.flatnonzero(keep)[np.argsort(vals[keep], kind="stable")]
        x = np.arange(idx.size)
        v = vals[idx]
        if f.low is not None:
            lo = np.array([_num(getattr(rows[j], f.low)) for j in idx])
            hi = np.array([_num(getattr(rows[j], f.high)) for j in idx])
            has = np.isfinite(lo) & np.isfinite(hi)
            ax.vlines(x[has], lo[has], hi[has], color="0.55", lw=1.0, label="90 % interval")
        if s.judged:
            ax.axhspan(s.band[0], s.band[1], color="tab:green", alpha=0.12, lw=0, label="family's band")
        ax.axhline(s.median, color="tab:green", lw=1.0, ls="--", label="median")
        red = np.array([(rows[j].log, f.column) in flagged for j in idx], dtype=bool)
        ax.plot(x[~red], v[~red], "o", ms=3.5, color="tab:blue", label="unit")
        if red.any():
            ax.plot(x[red], v[red], "D", ms=5, color="tab:red", label="out of family")
            for n, k in enumerate(np.flatnonzero(red)[:MAX_NAMED]):  # staggered: neighbours do not overprint
                ax.annotate(os.path.basename(rows[idx[k]].log), (x[k], v[k]), xytext=(4, 4 if n % 2 == 0 else -11),
                            textcoords="offset points", fontsize=7, color="tab:red")
        unit = f" ({f.unit})" if f.unit else ""
        ax.set_title(f"{f.label}{unit}: {s.n} logs, median {s.median:.4g}", fontsize=9, loc="left")
        ax.set_xlim(-1, max(idx.size, 1))
        ax.tick_params(labelsize=8)
        ax.grid(True, alpha=0.3)
        if i == len(summaries) - 1:
            ax.set_xlabel("logs, sorted by value", fontsize=8)
        else:
            ax.tick_params(labelbottom=False)
        if i == 0:
            ax.legend(fontsize=7, ncol=5, loc="upper left", framealpha=0.8)
        if v.size:
            hx.hist(v, bins=min(30, max(5, int(np.sqrt(v.size)) + 2)), orientation="horizontal", color="tab:blue",
                    alpha=0.7)
        if s.judged:
            hx.axhspan(s.band[0], s.band[1], color="tab:green", alpha=0.12, lw=0)
        hx.tick_params(labelleft=False, labelsize=7)
        if i == len(summaries) - 1:
            hx.set_xlabel("logs", fontsize=8)
    fig.suptitle(f"tiltlog survey: {len(result.rows)} logs, {len(result.out_of_family_logs())} out of family",
                 fontsize=11, y=1 - 0.12 / height_in)
    return fig
