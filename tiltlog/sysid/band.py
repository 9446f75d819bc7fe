"""What a log's motion lets one know: the excited band, and whether it separates pure delay from lag.

Below the sensor's bandwidth a lag is nearly a delay (first order: ``exp(-s tau)`` to second order
in ``s tau``), so a run that moves only slowly pins the *group* delay (pure delay + the lag's own)
but not how it splits. Then several families -- a slower lag with less pure delay, a faster one
with more -- predict the tilt equally well, and the pure delay a filter trusts is a guess.
:func:`separation_warning` says so, and what to record instead.
"""

from __future__ import annotations

import math

import numpy as np

from tiltlog.sysid.fit import BodeFit, significant_coherence

__all__ = ["excited_band", "separation_warning", "SPLIT_WIDTH_FRACTION", "SEPARATION_WARNING_START"]

#: How :func:`separation_warning`'s message begins (to find it among an identification's warnings).
SEPARATION_WARNING_START = "pure delay and lag cannot be told apart"

#: A pure-delay interval wider than this fraction of the group delay does not pin the split.
SPLIT_WIDTH_FRACTION = 0.25


#: Bins without significant coherence a band may span before it ends.
_MAX_GAP_BINS = 2


def excited_band(fit: BodeFit) -> tuple[float, float] | None:
    """The band (Hz) where the coherence holds: from the lowest fitted bin of significant coherence (0.1 %
    level) up through the next ones, across gaps of at most two bins (isolated coherent bins far above --
    quantisation of one slow motion in both channels -- are not motion the log excites)."""
    if fit.used is None:
        return None
    resp = fit.response
    m = np.asarray(fit.used, dtype=bool) & (resp.coherence >= significant_coherence(resp.n_segments))
    idx = np.flatnonzero(m)
    if idx.size == 0:
        return None
    gaps = np.flatnonzero(np.diff(idx) > _MAX_GAP_BINS + 1)
    last = idx[gaps[0]] if gaps.size else idx[-1]
    return float(resp.f_hz[idx[0]]), float(resp.f_hz[last])


def _record_up_to_hz(bandwidth_hz: float, group_delay_s: float, band_hi_hz: float) -> float:
    """Motion up to about twice the sensor's bandwidth, and twice what this log reached, separates them."""
    f = 2.0 * bandwidth_hz if math.isfinite(bandwidth_hz) else 1.0 / max(group_delay_s, 0.05)
    if math.isfinite(band_hi_hz):
        f = max(f, 2.0 * band_hi_hz)
    return float(f"{max(f, 0.5):.2g}")


def separation_warning(refined, band_hz: tuple[float, float] | None) -> str | None:
    """A warning when the excited band does not tell the pure delay from the lag (None when it does).

    Parameters
    ----------
    refined : TimeDomainFit
        The time-domain fit, with its held-out comparison and intervals.
    band_hz : tuple of float or None
        The excited band (:func:`excited_band`), for the message.
    """
    m = refined.model
    reasons = []
    iv = refined.intervals.get("delay_s") if refined.intervals is not None else None
    if iv is not None and iv[1] - iv[0] > SPLIT_WIDTH_FRACTION * max(m.group_delay_s, 1e-9):
        reasons.append(f"the pure delay's 90 % interval is {1e3 * iv[0]:.0f}-{1e3 * iv[1]:.0f} ms")
    rival_bw = math.inf
    if refined.holdout is not None:
        for kind in refined.holdout.plausible:
            if kind == m.kind or kind not in refined.candidates:
                continue
            other = refined.candidates[kind][0]
            lo, hi = iv if iv is not None else (m.delay_s, m.delay_s)
            if not lo <= other.delay_s <= hi:
                reasons.append(f"a {kind.replace('_', ' ')} lag with {1e3 * other.delay_s:.0f} ms pure delay "
                               f"predicts held-out stretches nearly as well")
                if math.isfinite(other.bandwidth_hz):
                    rival_bw = min(rival_bw, other.bandwidth_hz)
                break
    if not reasons:
        return None
    bw = min(m.bandwidth_hz, rival_bw)
    where = f" ({band_hz[0]:.2g}-{band_hz[1]:.2g} Hz)" if band_hz is not None else ""
    return (f"{SEPARATION_WARNING_START} in the excited band{where}: {'; '.join(reasons)}; "
            f"the group delay ({1e3 * m.group_delay_s:.0f} ms) is known, its split is not -- record a faster run, "
            f"motion up to {_record_up_to_hz(bw, m.group_delay_s, band_hz[1] if band_hz else math.nan):g} Hz")
