"""What ``tiltlog fuse`` prints: the method, where its delay came from, the parameters it ran with, and its
errors against the encoder over the evaluation window."""

from __future__ import annotations

import math

__all__ = ["format_fuse"]


def format_fuse(fused, label: str = "") -> str:
    """The lines ``fuse`` prints for a :class:`~tiltlog.analysis.FuseResult` of the log ``label``."""
    r = fused.result
    p = r.params
    lines = [f"{label}: method {r.method}  (delay N = {p.delay_samples} samples, {fused.delay_source})"]
    used = {k: v for k, v in r.estimate.params.items() if k != "method"}
    lines.append("  parameters: " + ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                                              for k, v in used.items()))
    if r.errors is not None:
        bw = r.bandwidth
        bw_text = ("n/a" if bw is None or not math.isfinite(bw.bandwidth_hz)
                   else (">= " if bw.lower_bound else "") + f"{bw.bandwidth_hz:.3g} Hz")
        lines.append(
            f"  against the encoder from {fused.window.start_s:.1f} s: RMS {r.errors.rms_deg:.3f} deg, "
            f"max {r.errors.max_deg:.3f} deg, bandwidth {bw_text}"
        )
    else:
        lines.append("  no encoder in the log: errors unavailable")
    return "\n".join(lines)
