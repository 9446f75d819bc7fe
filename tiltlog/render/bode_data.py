"""What the Bode figure of an identification shows (like the paper's Fig. 8), as data: no matplotlib here.

:func:`bode_spec` evaluates the identified model and the measured response on the figure's band and
returns a :class:`BodeSpec` of plain arrays and words, which :func:`tiltlog.render.bode_plot.draw_bode`
draws -- here or in a figure worker, which then needs neither scipy nor the sysid modules.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BodeSpec", "bode_spec", "COHERENCE_HOLDS", "coherent_band", "model_words", "low_bin_note",
           "LOW_BIN_DB"]

#: The lowest coherent bins differing from the fit by more than this (dB) get a note on the figure.
LOW_BIN_DB = 2.0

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


@dataclass(frozen=True, eq=False)
class BodeSpec:
    """The Bode figure's content: measured bins (``f_hz``, magnitude, phase with the pure delay removed,
    coherence; ``inside``: the bin lies in the excited band -- the others are drawn faint, and clipped
    at the limits), the model on a log grid (``fm_hz``; ``holds``: where the measurement holds,
    ``beyond``: the dashed rest, overlapping it by a point; its phase NaN where it steps by 180 deg at a
    zero of the lag, so no line joins the two sides), the band shown, the -3 dB marks, limits, words,
    notes (the phase steps, low bins that disagree with the fit) and the channel check's banner."""

    f_hz: np.ndarray
    mag_meas_db: np.ndarray
    ph_meas_deg: np.ndarray
    coherence: np.ndarray
    fm_hz: np.ndarray
    mag_model_db: np.ndarray
    ph_model_deg: np.ndarray
    holds: np.ndarray
    beyond: np.ndarray
    xlim_hz: tuple[float, float]
    mag_ylim_db: tuple[float, float]
    ph_ylim_deg: tuple[float, float]
    level_db: float
    bandwidth_hz: float
    delay_s: float
    group_delay_s: float
    reference: str
    words: str
    inside: np.ndarray | None = None
    band_hz: tuple[float, float] | None = None
    notes: tuple[str, ...] = ()
    banner: str | None = None


def low_bin_note(f_hz, mag_meas_db, mag_fit_db, coherence, inside, level: float = 0.9) -> str | None:
    """A note when the lowest bins lie off the fit although the coherence is high.

    The run of the lowest bins of ``inside`` (those up to the excited band's top) with coherence >= ``level`` that all differ from the fit by more
    than :data:`LOW_BIN_DB` in the same direction (None when there is none).
    """
    idx = np.flatnonzero(np.asarray(inside, bool) & (np.asarray(coherence) >= level))
    if idx.size == 0:
        return None
    d = np.asarray(mag_meas_db)[idx] - np.asarray(mag_fit_db)[idx]
    run = 0
    while run < d.size and abs(d[run]) > LOW_BIN_DB and np.sign(d[run]) == np.sign(d[0]):
        run += 1
    if run == 0:
        return None
    lo, hi = float(np.min(np.abs(d[:run]))), float(np.max(np.abs(d[:run])))
    where = "under" if d[0] < 0 else "over"
    amount = f"{lo:.1f}" if hi - lo < 0.1 else f"{lo:.1f}-{hi:.1f}"
    bins = "the lowest bin" if run == 1 else f"the lowest {run} bins"
    return (f"Note: {bins} ({float(f_hz[idx[0]]):.3g}"
            + ("" if run == 1 else f"-{float(f_hz[idx[run - 1]]):.3g}")
            + f" Hz) {'lies' if run == 1 else 'lie'} {amount} dB {where} the fit at coherence >= {level:g}. The fit is the time-domain one over "
            "the whole log, where the slowest motion is a small part; what the model leaves out acts there "
            "(a gain that changes with the motion, a slow offset or axis drift).")


def _phase_steps(ph_deg: np.ndarray) -> np.ndarray:
    """Indices ``i`` where the lag's phase steps by about 180 deg between grid points ``i`` and ``i + 1``
    (a zero of a moving average: its sign changes, the phase does not wrap)."""
    return np.flatnonzero(np.abs(np.diff(ph_deg)) > 90.0)


def bode_spec(ident, banner: str | None = None) -> BodeSpec:
    """The Bode figure of ``ident`` (an :class:`~tiltlog.sysid.identification.Identification` with a fit).

    The phase is referred to the identified pure delay (``phase + 360 f delay``: the lag's own phase,
    where a pure delay alone would be the 0 line), so no wrapping or unwrapping squeezes the
    informative band; where the lag's response changes sign (a moving average's zeros) the model's
    phase line is broken, not joined by a vertical stroke, and a note says so. The band shown is the
    identification's excited band (``excited_band_hz``; else coherence >= :data:`COHERENCE_HOLDS`) and
    a little beyond; the limits come from what lies inside it (the fit and the coherent bins): the
    bins outside are drawn faint and clipped at the limits. ``banner``: a failed channel check.

    Raises
    ------
    ValueError
        When the identification has no frequency response (``ident.fit is None``).
    """
    fit = ident.fit
    if fit is None:
        raise ValueError("no frequency response to plot: the identification has no Bode fit")
    resp = fit.response
    f, H, coh = resp.f_hz, resp.H, resp.coherence
    band = getattr(ident, "excited_band_hz", None)
    lo, hi = (float(band[0]), float(band[1])) if band is not None else coherent_band(f, coh)
    # from below the band too: a coherent bin under it is shown (faint), not dropped
    x_lo, x_hi = 0.8 * min(lo, fit.band_hz[0], coherent_band(f, coh)[0]), 2.0 * hi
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
    ph_model = np.degrees(np.unwrap(np.angle(Hm * np.exp(2j * np.pi * fm * tau))))
    # the model's phase at the bins: the branch nearest the line's (across a step: the nearer side)
    near = np.interp(f, fm, ph_model)
    at = np.degrees(np.angle(Hm_at * np.exp(2j * np.pi * f * tau)))
    ph_model_at = near + (at - near + 180.0) % 360.0 - 180.0
    ph_meas = ph_model_at + np.degrees(np.angle(H / Hm_at))
    steps = _phase_steps(ph_model)
    ph_model_drawn = ph_model.copy()
    ph_model_drawn[steps] = np.nan            # no stroke across a sign change
    mag_model = 20 * np.log10(np.maximum(np.abs(Hm), 1e-12))
    mag_meas = 20 * np.log10(np.maximum(np.abs(H), 1e-12))
    inside_m = (fm >= lo) & (fm <= hi)
    inside = (f >= lo * (1 - 1e-9)) & (f <= hi * (1 + 1e-9))
    # solid where the measurement holds (coherence at this frequency >= the level), dashed elsewhere
    holds = (fm <= hi) & (np.interp(fm, resp.f_hz, resp.coherence) >= COHERENCE_HOLDS)
    beyond = ~holds
    beyond[:-1] |= ~holds[1:]
    beyond[1:] |= ~holds[:-1]            # the dashed pieces meet the solid ones
    level = 20 * np.log10(abs(fit.gain)) - 3.0
    trusted = inside & (coh >= COHERENCE_HOLDS)
    ys = np.concatenate([mag_model[inside_m], mag_meas[trusted]])
    ps = np.concatenate([ph_model[inside_m], ph_meas[trusted]])
    ys = ys[np.isfinite(ys)] if np.isfinite(ys).any() else np.array([0.0])
    ps = ps[np.isfinite(ps)] if np.isfinite(ps).any() else np.array([0.0])
    pad = max(10.0, 0.1 * float(np.ptp(ps)))
    notes = []
    if steps.size and model.kind == "moving_average":
        at_hz = ", ".join(f"{fm[i]:.3g}" for i in steps[:3])
        notes.append(f"The model's response changes sign at {at_hz} Hz (a moving average over "
                     f"{1e3 * model.window_s:.0f} ms is zero at multiples of {1.0 / model.window_s:.3g} Hz): its phase "
                     "steps by 180 deg there -- not a wrap.")
    elif steps.size:
        notes.append("The lag's response changes sign where its phase line breaks: a 180 deg step, not a wrap.")
    low = low_bin_note(f, mag_meas, 20 * np.log10(np.maximum(np.abs(Hm_at), 1e-12)), coh, f <= hi * (1 + 1e-9))
    if low:
        notes.append(low)
    return BodeSpec(
        f_hz=f, mag_meas_db=mag_meas, ph_meas_deg=ph_meas, coherence=coh, fm_hz=fm, mag_model_db=mag_model,
        ph_model_deg=ph_model_drawn, holds=holds, beyond=beyond, xlim_hz=(float(x_lo), float(x_hi)),
        mag_ylim_db=(min(float(ys.min()), level) - 6.0, max(float(ys.max()), 0.0) + 3.0),
        ph_ylim_deg=(min(float(ps.min()), 0.0) - pad, max(float(ps.max()), 0.0) + pad),
        level_db=float(level), bandwidth_hz=float(ident.bandwidth_hz), delay_s=float(tau),
        group_delay_s=float(ident.group_delay_s), reference=str(resp.reference), words=model_words(ident),
        inside=inside, band_hz=(lo, hi), notes=tuple(notes), banner=banner,
    )
