"""What ``tiltlog tune`` prints: per method start vs searched, on the data fitted and held out."""

from __future__ import annotations

import math

from tiltlog.methods import REGISTRY

__all__ = ["tuning_dict", "format_tuning"]


def _n(x):
    return float(x) if x is not None and math.isfinite(x) else None


def _table(t) -> dict:
    return {k: _n(v) if isinstance(v, float) else v for k, v in t.items()}


def _labels(log_labels) -> list[str]:
    return log_labels.split(", ") if isinstance(log_labels, str) else list(log_labels)


def tuning_dict(result, log_labels: list[str], validate_labels: list[str]) -> dict:
    """``tune --json``: per method the start, searched and chosen parameters, RMS fitted and held out."""
    log_labels = _labels(log_labels)
    methods = {}
    for m, t in result.methods.items():
        methods[m] = {
            "start": _table(t.start),
            "tuned": _table(t.tuned),
            "chosen": "start" if t.kept_start else "tuned",
            "rms_start_deg": _n(t.rms_start_deg),
            "rms_tuned_deg": _n(t.rms_tuned_deg),
            "held_out_how": t.held_out_how,
            "held_out_start_deg": _n(t.held_out_start_deg),
            "held_out_tuned_deg": _n(t.held_out_tuned_deg),
            "validate_start_rms_deg": [_n(v) for v in t.validate_start_deg],
            "validate_tuned_rms_deg": [_n(v) for v in t.validate_tuned_deg],
            "held_out_rms_deg": [_n(v) for v in t.held_out_rms_deg],
            "at_bound": list(t.at_bound),
            "reason": t.reason,
            "start_from": t.start_from,
            "start_note": t.start_note,
            "evaluations": t.evaluations,
        }
    return {
        "logs": log_labels,
        "log": log_labels[0] if log_labels else "",
        "validate": validate_labels,
        "starting_values": dict(result.start.sources),
        "methods": methods,
        "paper_default_rms_deg": _n(result.paper_default_rms_deg),
        "paper_default_held_out_rms_deg": [_n(v) for v in result.paper_default_held_out_deg],
        "recommended": result.recommended,
        "recommended_reason": result.recommend_reason,
        "advice": result.advice,
    }


def _scale_line(scales: dict) -> str:
    """Which gyro scale each method ran with (the gyro reads scale x rate; the rate is divided by it)."""
    off = {m: v for m, v in scales.items() if v != 1.0}
    if not off:
        return "gyro scale used: 1 by every method (the gyro's rate as logged)"
    shown = ", ".join(f"{v:.4g} by {m}" for m, v in off.items())
    rest = [m for m in scales if m not in off]
    return f"gyro scale used: {shown}" + (f"; 1 by {', '.join(rest)}" if rest else "") + " (the rate divided by it)"


def _shown(m: str, p) -> str:
    method = REGISTRY[m]
    shown = ", ".join(f"{k}={p[k]:.3g}" for k in method.searched)
    if method.compensates_delay:
        shown += f", delay {1e3 * p['delay_s']:.1f} ms"
    if p.get("gyro_lag_s", 0) > 0:        # not searched: identified, and what the method runs with
        shown += f", gyro lag {1e3 * p['gyro_lag_s']:.1f} ms"
    if math.isfinite(p.get("gyro_range_dps", math.inf)):
        shown += f", gyro rail ±{p['gyro_range_dps']:.4g} deg/s"
    if p.get("gyro_scale", 1.0) != 1.0:   # not searched either: the rate is divided by it
        shown += f", gyro scale {p['gyro_scale']:.4g}"
    return shown


def format_tuning(result, log_labels: list[str], validate_labels: list[str]) -> str:
    """A table a person reads: RMS fitted and held out, start vs searched, what was kept and why."""
    log_labels = _labels(log_labels)
    lines = [f"tuned on {', '.join(log_labels)}"
             + (f"; --validate: {', '.join(validate_labels)}" if validate_labels else ""), ""]
    lines.append("starting values from the data:")
    for k, v in result.start.sources.items():
        lines.append(f"  {k:<18} {v}")
    how = next(iter(result.methods.values())).held_out_how
    lines += ["", f"held out: {how}" + ("; and the --validate logs" if validate_labels else ""), ""]
    head = (f"{'method':<8} {'fit start':>9} {'fit tuned':>9} {'held start':>10} {'held tuned':>10}"
            + (f" {'valid.':>7}" if validate_labels else "") + "  kept    parameters")
    lines += [head, "-" * len(head)]
    for m, t in result.methods.items():
        val = f" {sum(t.held_out_rms_deg) / len(t.held_out_rms_deg):>7.3f}" if t.held_out_rms_deg else ""
        kept = "start " if t.kept_start else "tuned "
        mark = " <- recommended" if m == result.recommended else ""
        lines.append(f"{m:<8} {t.rms_start_deg:>9.3f} {t.rms_tuned_deg:>9.3f} {t.held_out_start_deg:>10.3f} "
                     f"{t.held_out_tuned_deg:>10.3f}{val}  {kept}  {_shown(m, t.chosen)}{mark}")
    lines.append(_scale_line({m: float(t.chosen.get("gyro_scale", 1.0)) for m, t in result.methods.items()}))
    notes = [(m, t) for m, t in result.methods.items() if t.reason or t.start_note]
    if notes:
        lines.append("")
        for m, t in notes:
            lines.append(f"{m}: " + "; ".join(x for x in (t.start_note, t.reason) if x))
    pd = result.paper_default_rms_deg
    held = (f", --validate {sum(result.paper_default_held_out_deg) / len(result.paper_default_held_out_deg):.3f}"
            if result.paper_default_held_out_deg else "")
    lines += ["", f"paper with default parameters: RMS {pd:.3f} deg on the tuning logs{held}"]
    rec = result.methods[result.recommended]
    lines.append(f"recommended: {result.recommended} ({result.recommend_reason}"
                 + ("; with its starting values" if rec.kept_start else "") + ")")
    if result.advice:
        lines.append(f"note: {result.advice}")
    return "\n".join(lines)
