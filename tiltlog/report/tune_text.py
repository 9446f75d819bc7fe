"""What ``tiltlog tune`` prints: the tuning table (start vs tuned, tuning log vs held-out logs)."""

from __future__ import annotations

import math

__all__ = ["tuning_dict", "format_tuning"]


def _n(x):
    return float(x) if x is not None and math.isfinite(x) else None


def tuning_dict(result, log_label: str, validate_labels: list[str]) -> dict:
    """``tune --json``: per method the start and tuned parameters and RMS, and the recommendation."""
    methods = {}
    for m, t in result.methods.items():
        methods[m] = {
            "start": {k: _n(v) if isinstance(v, float) else v for k, v in t.start.to_dict().items()},
            "tuned": {k: _n(v) if isinstance(v, float) else v for k, v in t.tuned.to_dict().items()},
            "rms_start_deg": _n(t.rms_start_deg),
            "rms_tuned_deg": _n(t.rms_tuned_deg),
            "held_out_rms_deg": [_n(v) for v in t.held_out_rms_deg],
            "evaluations": t.evaluations,
        }
    return {
        "log": log_label,
        "validate": validate_labels,
        "starting_values": dict(result.start.sources),
        "methods": methods,
        "paper_default_rms_deg": _n(result.paper_default_rms_deg),
        "paper_default_held_out_rms_deg": [_n(v) for v in result.paper_default_held_out_deg],
        "recommended": result.recommended,
    }


def _scale_line(scales: dict) -> str:
    """Which gyro scale each method ran with (the gyro reads scale x rate; the rate is divided by it)."""
    off = {m: v for m, v in scales.items() if v != 1.0}
    if not off:
        return "gyro scale used: 1 by every method (the gyro's rate as logged)"
    shown = ", ".join(f"{v:.4g} by {m}" for m, v in off.items())
    rest = [m for m in scales if m not in off]
    return f"gyro scale used: {shown}" + (f"; 1 by {', '.join(rest)}" if rest else "") + " (the rate divided by it)"


def format_tuning(result, log_label: str, validate_labels: list[str]) -> str:
    """A table a person reads: RMS at the start, tuned, and held out, per method."""
    lines = [f"tuned on {log_label}" + (f"; held out: {', '.join(validate_labels)}" if validate_labels else ""), ""]
    lines.append("starting values from the data:")
    for k, v in result.start.sources.items():
        if v != "default":
            lines.append(f"  {k:<14} {v}")
    lines.append("")
    head = f"{'method':<8} {'RMS start':>10} {'RMS tuned':>10} {'held-out':>10}  parameters"
    lines += [head, "-" * len(head)]
    for m, t in result.methods.items():
        held = f"{t.held_out_mean_deg:.3f}" if t.held_out_rms_deg else "-"
        p = t.tuned.to_dict()
        from tiltlog.tune import SEARCH_SPACE

        shown = ", ".join(f"{k}={p[k]:.3g}" for k in SEARCH_SPACE[m])
        if m in ("cf", "mkf", "paper", "horizon"):
            shown += f", N={p['delay_samples']}"
        if p["gyro_lag_s"] > 0:        # not searched: identified, and what the method runs with
            shown += f", gyro lag {1e3 * p['gyro_lag_s']:.1f} ms"
        if math.isfinite(p["gyro_range_dps"]):
            shown += f", gyro rail ±{p['gyro_range_dps']:.4g} deg/s"
        if p["gyro_scale"] != 1.0:     # not searched either: the rate is divided by it
            shown += f", gyro scale {p['gyro_scale']:.4g}"
        mark = " <- recommended" if m == result.recommended else ""
        lines.append(f"{m:<8} {t.rms_start_deg:>10.3f} {t.rms_tuned_deg:>10.3f} {held:>10}  {shown}{mark}")
    lines.append(_scale_line({m: t.tuned.gyro_scale for m, t in result.methods.items()}))
    pd = result.paper_default_rms_deg
    held = (f", held-out {sum(result.paper_default_held_out_deg) / len(result.paper_default_held_out_deg):.3f}"
            if result.paper_default_held_out_deg else "")
    lines += ["", f"paper with default parameters: RMS {pd:.3f} deg{held}"]
    rec = result.methods[result.recommended]
    basis = "held-out" if rec.held_out_rms_deg else "tuning-log"
    lines.append(f"recommended: {result.recommended} (lowest {basis} RMS, {rec.score_deg:.3f} deg)")
    return "\n".join(lines)
