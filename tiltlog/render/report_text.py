"""What ``tiltlog report`` prints: one line per log (the recommended method and its errors before and
after), then where ``report.md`` went."""

from __future__ import annotations

import os
from typing import Mapping

__all__ = ["format_report_summary"]


def format_report_summary(metrics: Mapping, out_dir: str | os.PathLike) -> str:
    """The lines ``report`` prints for its ``metrics.json`` object ``metrics`` written into ``out_dir``."""
    lines = []
    for entry in metrics["logs"]:
        rec = entry["recommended"]
        m = entry["methods"].get(rec, {})
        before = entry["methods"].get("tilt", {})
        if not rec:
            lines.append(f"{entry['log']}: nothing recommended: {entry['recommended_reason']}")
        elif m.get("rms_deg") is not None and before.get("rms_deg") is not None:
            lines.append(f"{entry['log']}: recommended {rec}: RMS {before['rms_deg']:.2f} -> {m['rms_deg']:.2f} deg, "
                         f"max {before['max_deg']:.2f} -> {m['max_deg']:.2f} deg")
        else:
            lines.append(f"{entry['log']}: recommended {rec} (no encoder: errors unavailable)")
        choice = entry.get("sensor_choice")
        if choice:  # report --params: which sensor model ran, and why
            lines.append(f"{entry['log']}: sensor model: {choice['used']}: {choice['reason']}")
    lines.append(f"wrote {os.path.join(out_dir, 'report.md')}")
    return "\n".join(lines)
