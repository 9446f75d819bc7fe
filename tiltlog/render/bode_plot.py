"""The Bode figure of an identification (like the paper's Fig. 8), drawn: measured vs fitted, -3 dB marked.

What it shows is computed by :func:`tiltlog.render.bode_data.bode_spec`; :func:`draw_bode` only draws
that :class:`~tiltlog.render.bode_data.BodeSpec`.
"""

from __future__ import annotations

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
    sc = ax_mag.scatter(s.f_hz, s.mag_meas_db, c=s.coherence, cmap="viridis", vmin=0, vmax=1, s=14, zorder=3,
                        label=f"measured: tilt sensor / {s.reference} (colour: coherence)")
    ax_ph.scatter(s.f_hz, s.ph_meas_deg, c=s.coherence, cmap="viridis", vmin=0, vmax=1, s=14, zorder=3)
    for a, y in ((ax_mag, s.mag_model_db), (ax_ph, s.ph_model_deg)):
        a.plot(s.fm_hz, np.where(s.holds, y, np.nan), color="C3", lw=2, ls="-",
               label=f"fit: {s.words}" if a is ax_mag else None)
        a.plot(s.fm_hz, np.where(s.beyond, y, np.nan), color="C3", lw=1.5, ls="--",
               label=f"fit where coherence < {COHERENCE_HOLDS:g} (not measured)" if a is ax_mag else None)
        a.set_xscale("log")
        a.grid(True, which="both", alpha=0.3)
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
        f"Tilt sensor frequency characteristic: bandwidth {bw:.3g} Hz, "
        f"group delay {1e3 * s.group_delay_s:.0f} ms",
        y=1.0 if own else None,  # our layout: where it goes anyway, without measuring the tick labels
    )
    if own:
        fig.legend(*ax_mag.get_legend_handles_labels(), loc="lower center", fontsize="small", ncol=1,
                   bbox_to_anchor=(0.5, 0.005), frameon=False)
        fig.colorbar(sc, cax=fig.add_axes([0.885, 0.3, 0.022, 0.6]), label="coherence")
    else:
        ax_mag.legend(loc="lower left", fontsize="small")
        fig.colorbar(sc, ax=[ax_mag, ax_ph], label="coherence", shrink=0.8)
    return fig
