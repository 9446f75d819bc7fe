"""The Bode figure of an identification (like the paper's Fig. 8): measured vs fitted, -3 dB marked.

Compute apart from drawing: this module only draws an :class:`~tiltlog.sysid.identify.Identification`.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_bode", "COHERENCE_HOLDS", "coherent_band", "model_words"]

#: Coherence from which a measured bin is trusted (the fit is drawn solid where the measurement
#: holds at this level, dashed beyond).
COHERENCE_HOLDS = 0.5


def model_words(ident) -> str:
    """The identified model in words with units, e.g. "moving-average lag over 622 ms + pure delay 188 ms"."""
    m = ident.model
    lag = {
        "first_order": lambda: f"first-order lag, time constant {1e3 * m.tau_s:.0f} ms",
        "second_order": lambda: f"second-order lag, natural frequency {m.f0_hz:.3g} Hz, damping {m.zeta:.2g}",
        "moving_average": lambda: f"moving-average lag over {1e3 * m.window_s:.0f} ms",
        "none": lambda: "no lag",
    }[m.kind]()
    text = f"{lag} + pure delay {1e3 * ident.delay_s:.0f} ms ({ident.delay_samples} samples)"
    if m.accel_s2 > 0:
        text += f" + accelerometer {100 * m.lever_arm_m:.1f} cm from the pivot"
    return text


def coherent_band(f_hz: np.ndarray, coherence: np.ndarray, level: float = COHERENCE_HOLDS) -> tuple[float, float]:
    """The band the log excites: the first run of bins whose coherence reaches ``level``.

    Up to three bins below the level inside the run (a notch of the lag, where the tilt carries
    little) do not end it; isolated coherent bins far above it (chance) do not extend it. Falls
    back to the whole range when no bin reaches it.
    """
    ok = np.asarray(coherence) >= level
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return float(f_hz[0]), float(f_hz[-1])
    end = idx[0]
    for i in idx[1:]:
        if i - end > 4:
            break
        end = i
    return float(f_hz[idx[0]]), float(f_hz[end])


def plot_bode(ident, ax=None) -> Figure:
    """Draw the measured and fitted frequency response of the tilt sensor.

    The phase is drawn with the identified pure delay taken out (``phase + 360 f delay``: the
    lag's own phase, where a pure delay alone would be the 0 line), so no wrapping or unwrapping
    squeezes the informative band. The axes cover the band the log excites (coherence
    >= :data:`COHERENCE_HOLDS`) and a little beyond; the fit is solid where the coherence holds
    and dashed beyond it. The legend says in words and units what was fitted, below the axes.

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
    own = ax is None
    if own:
        fig = Figure(figsize=(8.0, 7.0))  # fixed margins: constrained layout costs ~0.5 s here
        ax_mag, ax_ph = fig.subplots(2, 1, sharex=True)
        fig.subplots_adjust(left=0.11, right=0.86, top=0.94, bottom=0.25, hspace=0.08)
    else:
        ax_mag, ax_ph = ax
        fig = ax_mag.figure
    resp = fit.response
    f, H, coh = resp.f_hz, resp.H, resp.coherence
    lo, hi = coherent_band(f, coh)
    x_lo, x_hi = 0.8 * min(lo, fit.band_hz[0]), 2.0 * hi
    shown = (f >= x_lo) & (f <= x_hi)
    f, H, coh = f[shown], H[shown], coh[shown]
    if f.size > 300:  # a long log has thousands of bins, crowded at the top of a log axis: thin them there
        keep = np.unique(np.searchsorted(f, np.geomspace(f[0], f[-1], 300)).clip(0, f.size - 1))
        f, H, coh = f[keep], H[keep], coh[keep]
    fm = np.geomspace(x_lo, x_hi, 400)
    model = ident.model
    Hm = fit.predicted(fm, model)        # the identified model (refined in the time domain, if it was)
    Hm_at = fit.predicted(f, model)
    tau = ident.delay_s
    # phase referred to the pure-delay line: the model's (unwrapped) lag phase, the measurement beside it
    ph_model = np.degrees(np.unwrap(np.angle(Hm * np.exp(2j * np.pi * fm * tau))))
    ph_meas = np.interp(f, fm, ph_model) + np.degrees(np.angle(H / Hm_at))
    mag_model = 20 * np.log10(np.maximum(np.abs(Hm), 1e-12))
    mag_meas = 20 * np.log10(np.maximum(np.abs(H), 1e-12))

    sc = ax_mag.scatter(f, mag_meas, c=coh, cmap="viridis", vmin=0, vmax=1, s=14, zorder=3,
                        label=f"measured: tilt sensor / {resp.reference} (colour: coherence)")
    ax_ph.scatter(f, ph_meas, c=coh, cmap="viridis", vmin=0, vmax=1, s=14, zorder=3)
    inside = fm <= hi
    # solid where the measurement holds (coherence at this frequency >= the level), dashed elsewhere
    holds = inside & (np.interp(fm, resp.f_hz, resp.coherence) >= COHERENCE_HOLDS)
    beyond = ~holds
    beyond[:-1] |= ~holds[1:]
    beyond[1:] |= ~holds[:-1]            # the dashed pieces meet the solid ones
    words = model_words(ident)
    for a, y in ((ax_mag, mag_model), (ax_ph, ph_model)):
        a.plot(fm, np.where(holds, y, np.nan), color="C3", lw=2, ls="-",
               label=f"fit: {words}" if a is ax_mag else None)
        a.plot(fm, np.where(beyond, y, np.nan), color="C3", lw=1.5, ls="--",
               label=f"fit where coherence < {COHERENCE_HOLDS:g} (not measured)" if a is ax_mag else None)
        a.set_xscale("log")
        a.grid(True, which="both", alpha=0.3)
        a.set_xlim(x_lo, x_hi)
    ax_ph.axhline(0, color="0.4", lw=0.8, ls=":")
    ax_mag.plot([], [], color="0.4", lw=0.8, ls=":", label=f"phase 0: a pure {1e3 * tau:.0f} ms delay alone")
    bw = ident.bandwidth_hz
    level = 20 * np.log10(abs(fit.gain)) - 3.0
    if np.isfinite(bw) and x_lo <= bw <= x_hi:
        ax_mag.axvline(bw, color="C3", ls=":", lw=1)
        ax_mag.plot([bw], [level], "v", color="C3", ms=9, ls="none", label=f"-3 dB bandwidth {bw:.3g} Hz")
        ax_ph.axvline(bw, color="C3", ls=":", lw=1)
    ax_mag.axhline(level, color="0.5", ls="--", lw=0.8)
    # y limits from what is trusted: the coherent measurements and the fit in the shown band
    trusted = coh >= COHERENCE_HOLDS
    ys = np.concatenate([mag_model[inside], mag_meas[trusted]])
    ax_mag.set_ylim(min(float(ys.min()), level) - 6.0, max(float(ys.max()), 0.0) + 3.0)
    ps = np.concatenate([ph_model, ph_meas[trusted]])
    pad = max(10.0, 0.1 * float(np.ptp(ps)))
    ax_ph.set_ylim(min(float(ps.min()), 0.0) - pad, max(float(ps.max()), 0.0) + pad)
    ax_mag.set_ylabel("magnitude [dB]")
    ax_ph.set_ylabel("phase, pure delay removed [deg]")
    ax_ph.set_xlabel("frequency [Hz]")
    ax_mag.set_title(
        f"Tilt sensor frequency characteristic: bandwidth {bw:.3g} Hz, "
        f"group delay {1e3 * ident.group_delay_s:.0f} ms",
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
