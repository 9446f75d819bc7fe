"""The Bode figure of an identification (like the paper's Fig. 8): measured vs fitted, -3 dB marked.

Compute apart from drawing: this module only draws an :class:`~tiltlog.sysid.identify.Identification`.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_bode"]


def _model_label(ident) -> str:
    m = ident.model
    params = ", ".join(f"{k}={v:.3g}" for k, v in m.params().items())
    return (
        f"{m.kind.replace('_', '-')} fit ({params}{', ' if params else ''}"
        f"pure delay {1e3 * ident.delay_s:.1f} ms = {ident.delay_samples} samples"
        + (f", lever arm {100 * m.lever_arm_m:.1f} cm" if m.accel_s2 > 0 else "")
        + ")"
    )


def plot_bode(ident, ax=None) -> Figure:
    """Draw the measured and fitted frequency response of the tilt sensor.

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
    fit = ident.fit
    if fit is None:
        raise ValueError("no frequency response to plot: the identification has no Bode fit")
    if ax is None:
        fig = Figure(figsize=(8.0, 6.5))  # fixed margins: constrained layout costs ~0.5 s here
        ax_mag, ax_ph = fig.subplots(2, 1, sharex=True)
        fig.subplots_adjust(left=0.1, right=0.86, top=0.94, bottom=0.08, hspace=0.08)
    else:
        ax_mag, ax_ph = ax
        fig = ax_mag.figure
    resp = fit.response
    f, H, coh = resp.f_hz, resp.H, resp.coherence
    shown = (f <= 1.5 * fit.band_hz[1]) & (f >= 0.5 * fit.band_hz[0])
    f, H, coh = f[shown], H[shown], coh[shown]
    if f.size > 300:  # a long log has thousands of bins, crowded at the top of a log axis: thin them there
        keep = np.unique(np.searchsorted(f, np.geomspace(f[0], f[-1], 300)).clip(0, f.size - 1))
        f, H, coh = f[keep], H[keep], coh[keep]
    fm = np.geomspace(f.min(), f.max(), 400)
    Hm = fit.predicted(fm, ident.model)        # the identified model (refined in the time domain, if it was)
    Hm_at = fit.predicted(f, ident.model)
    # the measured phase drawn as the model's unwrapped phase plus the wrapped difference: no 360° jumps
    ph_model = np.degrees(np.unwrap(np.angle(Hm)))
    ph_model_at = np.interp(f, fm, ph_model)
    ph_meas = ph_model_at + np.degrees(np.angle(H / Hm_at))

    sc = ax_mag.scatter(f, 20 * np.log10(np.abs(H)), c=coh, cmap="viridis", vmin=0, vmax=1, s=14,
                        label=f"measured (tilt / {resp.reference})", zorder=3)
    ax_ph.scatter(f, ph_meas, c=coh, cmap="viridis", vmin=0, vmax=1, s=14, zorder=3)
    ax_mag.plot(fm, 20 * np.log10(np.abs(Hm)), color="C3", lw=2, label=_model_label(ident))
    ax_ph.plot(fm, ph_model, color="C3", lw=2)
    for a in (ax_mag, ax_ph):
        a.axvspan(*fit.band_hz, color="0.92", zorder=0, label="fit band" if a is ax_mag else None)
        a.set_xscale("log")
        a.grid(True, which="both", alpha=0.3)
    bw = ident.bandwidth_hz
    if np.isfinite(bw) and fm.min() <= bw <= fm.max():
        level = 20 * np.log10(abs(fit.gain)) - 3.0
        ax_mag.axvline(bw, color="C3", ls=":", lw=1)
        ax_mag.plot([bw], [level], "v", color="C3", ms=9, label=f"-3 dB at {bw:.3g} Hz")
        ax_ph.axvline(bw, color="C3", ls=":", lw=1)
    ax_mag.axhline(20 * np.log10(abs(fit.gain)) - 3.0, color="0.5", ls="--", lw=0.8)
    ax_mag.set_ylabel("|H| (dB)")
    ax_ph.set_ylabel("phase (deg)")
    ax_ph.set_xlabel("frequency (Hz)")
    ax_mag.set_title(
        f"Tilt sensor frequency characteristic -- bandwidth {bw:.3g} Hz, "
        f"group delay {1e3 * ident.group_delay_s:.0f} ms",
        y=1.0 if ax is None else None,  # our layout: where it goes anyway, without measuring the tick labels
    )
    ax_mag.legend(loc="lower left", fontsize="small")
    if ax is None:
        fig.colorbar(sc, cax=fig.add_axes([0.885, 0.15, 0.022, 0.7]), label="coherence")
    else:
        fig.colorbar(sc, ax=[ax_mag, ax_ph], label="coherence", shrink=0.8)
    return fig
