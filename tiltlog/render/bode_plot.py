"""The Bode figure of an identification (like the paper's Fig. 8), drawn: measured vs fitted, -3 dB marked.

What it shows is computed by :func:`tiltlog.render.bode_data.bode_spec`; :func:`draw_bode` only draws
that :class:`~tiltlog.render.bode_data.BodeSpec`.
"""

from __future__ import annotations

import textwrap

import numpy as np
from matplotlib.figure import Figure

from tiltlog.render.bode_data import COHERENCE_HOLDS, BodeSpec, bode_spec

__all__ = ["plot_bode", "draw_bode"]


def plot_bode(ident, ax=None) -> Figure:
    """Draw the measured and fitted frequency response of the tilt sensor (see :func:`bode_spec`).

    Parameters
    ----------
    ident : Identification
        The result of :func:`tiltlog.sysid.identify.identify` (must hold a fit).
    ax : sequence of two matplotlib Axes, or None
        ``(magnitude_ax, phase_ax)`` to draw into; None makes a new figure (no pyplot, so
        it is safe under any backend).

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        When the identification has no frequency response (``ident.fit is None``).
    """
    return draw_bode(bode_spec(ident), ax)


def draw_bode(spec: BodeSpec, ax=None) -> Figure:
    """The figure of ``spec``: magnitude over phase, log frequency, measured bins coloured by coherence,
    the fit solid where the measurement holds and dashed beyond, the legend in words below the axes.

    ``ax``: ``(magnitude_ax, phase_ax)`` to draw into (default: a new figure).
    """
    own = ax is None
    if own:
        fig = Figure(figsize=(8.0, 7.0))  # fixed margins: constrained layout costs ~0.5 s here
        ax_mag, ax_ph = fig.subplots(2, 1, sharex=True)
        fig.subplots_adjust(left=0.11, right=0.86, top=0.94, bottom=0.25, hspace=0.08)
    else:
        ax_mag, ax_ph = ax
        fig = ax_mag.figure
    s = spec
    inside = s.inside if s.inside is not None else np.ones(s.f_hz.size, bool)
    sc = None
    for a, y, lim in ((ax_mag, s.mag_meas_db, s.mag_ylim_db), (ax_ph, s.ph_meas_deg, s.ph_ylim_deg)):
        yc = np.clip(y, *lim)            # outside the limits: on the edge, as a triangle pointing out
        out = (y < lim[0]) | (y > lim[1])
        for mask, alpha, size in ((inside & ~out, 1.0, 14), (~inside & ~out, 0.25, 10)):
            if mask.any():
                h = a.scatter(s.f_hz[mask], yc[mask], c=s.coherence[mask], cmap="viridis", vmin=0, vmax=1, s=size,
                              zorder=3, alpha=alpha,
                              label=(f"measured: tilt sensor / {s.reference} (colour: coherence)"
                                     if a is ax_mag and alpha == 1.0 else None))
                sc = h if alpha == 1.0 or sc is None else sc
        for marker, edge in (("^", y > lim[1]), ("v", y < lim[0])):
            if edge.any():
                a.scatter(s.f_hz[edge], yc[edge], marker=marker, c=s.coherence[edge], cmap="viridis", vmin=0,
                          vmax=1, s=16, alpha=0.35, zorder=3, clip_on=False)
    if s.band_hz is not None:
        for a in (ax_mag, ax_ph):
            a.axvspan(s.band_hz[0], s.band_hz[1], color="0.93", lw=0, zorder=0)
        ax_mag.fill_between([], [], color="0.93", label=f"excited band {s.band_hz[0]:.3g}-{s.band_hz[1]:.3g} Hz "
                            "(outside: faint, clipped at the limits)")
    for a, y in ((ax_mag, s.mag_model_db), (ax_ph, s.ph_model_deg)):
        a.plot(s.fm_hz, np.where(s.holds, y, np.nan), color="C3", lw=2, ls="-",
               label=f"fit: {s.words}" if a is ax_mag else None)
        a.plot(s.fm_hz, np.where(s.beyond, y, np.nan), color="C3", lw=1.5, ls="--",
               label=f"fit where coherence < {COHERENCE_HOLDS:g} (not measured)" if a is ax_mag else None)
        a.set_xscale("log")
        a.grid(True, which="both", alpha=0.3)
        _readable_ticks(a)
        a.set_xlim(*s.xlim_hz)
    ax_ph.axhline(0, color="0.4", lw=0.8, ls=":")
    ax_mag.plot([], [], color="0.4", lw=0.8, ls=":", label=f"phase 0: a pure {1e3 * s.delay_s:.0f} ms delay alone")
    bw = s.bandwidth_hz
    if np.isfinite(bw) and s.xlim_hz[0] <= bw <= s.xlim_hz[1]:
        ax_mag.axvline(bw, color="C3", ls=":", lw=1)
        ax_mag.plot([bw], [s.level_db], "v", color="C3", ms=9, ls="none", label=f"-3 dB bandwidth {bw:.3g} Hz")
        ax_ph.axvline(bw, color="C3", ls=":", lw=1)
    ax_mag.axhline(s.level_db, color="0.5", ls="--", lw=0.8)
    ax_mag.set_ylim(*s.mag_ylim_db)
    ax_ph.set_ylim(*s.ph_ylim_deg)
    ax_mag.set_ylabel("magnitude [dB]")
    ax_ph.set_ylabel("phase, pure delay removed [deg]")
    ax_ph.set_xlabel("frequency [Hz]")
    ax_mag.set_title(
        f"Tilt sensor frequency characteristic: bandwidth {bw:.3g} Hz"
        + (" (beyond the excited band: the model's)" if s.band_hz is not None and np.isfinite(bw) and bw > s.band_hz[1]
           else "") + ", "
        f"group delay {1e3 * s.group_delay_s:.0f} ms",
        y=1.0 if own else None,  # our layout: where it goes anyway, without measuring the tick labels
    )
    if own:
        notes = "\n".join(textwrap.fill(n, 115) for n in s.notes)
        n_lines = notes.count("\n") + 1 if notes else 0
        if n_lines:                       # the notes go under the legend: the figure grows to hold them
            w, h = fig.get_size_inches()
            extra = 0.17 * n_lines + 0.1
            fig.set_size_inches(w, h + extra)
            for a in (ax_mag, ax_ph):
                x0, y0, x1, y1 = a.get_position().extents
                a.set_position([x0, (y0 * h + extra) / (h + extra), x1 - x0, (y1 - y0) * h / (h + extra)])
            fig.text(0.5, 0.005, notes, ha="center", va="bottom", fontsize="x-small", color="0.25")
            bottom = (extra + 0.02) / (h + extra)
        else:
            bottom = 0.005
        fig.legend(*ax_mag.get_legend_handles_labels(), loc="lower center", fontsize="small", ncol=1,
                   bbox_to_anchor=(0.5, bottom), frameon=False)
        y0, y1 = ax_ph.get_position().y0, ax_mag.get_position().y1
        if sc is not None:
            fig.colorbar(sc, cax=fig.add_axes([0.885, y0 + 0.05 * (y1 - y0), 0.022, 0.9 * (y1 - y0)]),
                         label="coherence")
        if s.banner:
            from tiltlog.render.banner import banner

            banner(fig, s.banner)
    else:
        ax_mag.legend(loc="lower left", fontsize="small")
        if sc is not None:
            fig.colorbar(sc, ax=[ax_mag, ax_ph], label="coherence", shrink=0.8)
    return fig


def _readable_ticks(ax) -> None:
    """Log-axis tick labels that do not run into each other: plain numbers (0.2, 0.5, 1, 2, 5), no minor labels."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 3.0, 5.0)))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())
