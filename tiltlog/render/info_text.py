"""What ``tiltlog info`` shows: a summary of a loaded :class:`~tiltlog.log.Log`."""

from __future__ import annotations

import math

import numpy as np

from tiltlog.log import Log

__all__ = ["log_summary", "format_summary", "listing_dicts", "format_listing"]


def _finite(x: float) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def log_summary(log: Log) -> dict:
    """Summarise a log as a JSON-ready dict.

    Parameters
    ----------
    log : Log
        The loaded log.

    Returns
    -------
    dict
        ``source``, ``sample_rate_hz`` (base rate), ``duration_s``, ``n_samples``, ``time_source``,
        ``channels`` (per channel: source, unit in the file, own rate, samples, held fraction, update rate,
        jitter, range in internal units, and ``problem`` when the channel carries no signal), ``gaps``, ``gyro_saturation_fraction``, ``gyro_saturation_dps``,
        ``tilt_update_fraction`` and ``warnings``.
    """
    channels = {}
    for name, info in log.channels.items():
        channels[name] = {
            "source": info.source,
            "unit": info.unit,
            "internal_unit": "deg/s" if name == "gyro" else "deg",
            "rate_hz": _finite(info.rate_hz),
            "n_samples": int(info.n_samples),
            "held_fraction": _finite(info.held_fraction),
            "update_rate_hz": _finite(info.update_rate_hz),
            "jitter_s": _finite(info.jitter_s),
            "min": _finite(info.min),
            "max": _finite(info.max),
        }
        if getattr(info, "problem", ""):
            channels[name]["problem"] = info.problem  # only when there is one (the key says: look here)
    return {
        "source": log.source,
        "sample_rate_hz": float(log.sample_rate_hz),
        "duration_s": float(log.duration_s),
        "n_samples": int(log.n_samples),
        "time_source": str(log.time_source),
        "has_encoder": log.has_encoder,
        "channels": channels,
        "gaps": [
            {"channel": g.channel, "start_s": float(g.start_s), "end_s": float(g.end_s)} for g in log.gaps
        ],
        "gyro_saturation_fraction": float(log.gyro_saturation_fraction),
        "gyro_saturation_dps": _finite(log.gyro_saturation_dps) if log.gyro_saturation_dps is not None else None,
        "tilt_update_fraction": float(np.mean(log.tilt_new)) if log.n_samples else 0.0,
        "warnings": list(log.warnings),
    }


def _fmt(x: float | None, spec: str = ".4g") -> str:
    return "-" if x is None else format(x, spec)


def format_summary(summary: dict) -> str:
    """Render :func:`log_summary` output as the human-readable ``tiltlog info`` text."""
    s = summary
    w = max([34] + [len(c["source"]) for c in s["channels"].values()])  # a source is never cut (its joint name)
    lines = [
        f"log          {s['source'] or '(in memory)'}",
        f"base rate    {s['sample_rate_hz']:.6g} Hz   samples {s['n_samples']}   duration {s['duration_s']:.3f} s",
        f"time source  {s['time_source'] or '-'}",
        "",
        f"{'channel':<8} {'source':<{w}} {'unit':<7} {'rate Hz':>9} {'samples':>9} {'held':>6} "
        f"{'upd Hz':>8} {'jitter ms':>9} {'min':>9} {'max':>9}",
    ]
    for name, c in s["channels"].items():
        jitter_ms = None if c["jitter_s"] is None else 1e3 * c["jitter_s"]
        held = "-" if c["held_fraction"] is None else f"{100 * c['held_fraction']:.0f}%"
        if c.get("problem"):
            held = "CONST"
        lines.append(
            f"{name:<8} {c['source']:<{w}} {c['unit'] or '-':<7} {_fmt(c['rate_hz']):>9} "
            f"{c['n_samples']:>9} {held:>6} {_fmt(c['update_rate_hz']):>8} {_fmt(jitter_ms, '.3f'):>9} "
            f"{_fmt(c['min'], '.2f'):>9} {_fmt(c['max'], '.2f'):>9}"
        )
    if not s["has_encoder"]:
        lines.append("(no encoder: error metrics against a reference will be unavailable)")
    lines.append("")
    sat = s["gyro_saturation_fraction"]
    level = s["gyro_saturation_dps"]
    lines.append(
        f"gyro saturation  {100 * sat:.2f}% of samples"
        + (f" at +/-{level:.1f} deg/s" if level is not None and sat > 0 else "")
    )
    lines.append(f"tilt updates     {100 * s['tilt_update_fraction']:.1f}% of base-rate samples carry a new tilt value")
    if s["gaps"]:
        lines.append(f"gaps             {len(s['gaps'])}:")
        for g in s["gaps"][:10]:
            lines.append(f"  {g['channel']:<8} {g['start_s']:.3f} s .. {g['end_s']:.3f} s ({g['end_s'] - g['start_s']:.3f} s)")
        if len(s["gaps"]) > 10:
            lines.append(f"  ... and {len(s['gaps']) - 10} more")
    else:
        lines.append("gaps             none")
    problems = [c["problem"] for c in s["channels"].values() if c.get("problem")]
    if problems:
        lines[3:3] = ["", "PROBLEM:"] + [f"  ! {p}" for p in problems]
    rest = [w for w in s["warnings"] if w not in problems]
    if rest:
        lines.append("warnings:")
        lines.extend(f"  - {w}" for w in rest)
    return "\n".join(lines)


def listing_dicts(listing) -> list[dict]:
    """:func:`tiltlog.io.formats.list_log` output as JSON-ready dicts (``info --all --json``)."""
    return [
        {"topic": t.topic, "schema": t.schema, "n_messages": int(t.n_messages), "rate_hz": _finite(t.rate_hz),
         "n_sampled": int(t.n_sampled),
         "fields": [{"path": f.path, "min": _finite(f.min), "max": _finite(f.max), "n_values": int(f.n_values)}
                    for f in t.fields]}
        for t in listing
    ]


def format_listing(listing) -> str:
    """Every topic and numeric field (or CSV column), like ``mcap info``, with value ranges.

    MCAP fields are printed as ``--map`` sources; a constant field is marked (the wrong axis?).
    """
    lines = ["", "every topic and numeric field (--all):" if any(t.fields and t.topic.startswith("/")
                                                                     for t in listing) else "every column (--all):"]
    lines.append(f"  {'source':<52} {'messages':>9} {'rate Hz':>9} {'min':>11} {'max':>11}")
    for t in listing:
        if t.topic.startswith("column "):
            f = t.fields[0]
            flag = "  constant" if t.n_messages and f.min == f.max else ""
            lines.append(f"  {t.topic[:52]:<52} {t.n_messages:>9} {_fmt(_finite(t.rate_hz)):>9} "
                         f"{_fmt(_finite(f.min), '.4g'):>11} {_fmt(_finite(f.max), '.4g'):>11}{flag}")
            continue
        sampled = f", ranges over {t.n_sampled} sampled messages" if t.n_sampled < t.n_messages else ""
        lines.append(f"  {t.topic} ({t.schema}{sampled})")
        lines.append(f"  {'':<52} {t.n_messages:>9} {_fmt(_finite(t.rate_hz)):>9}")
        for f in t.fields:
            flag = "  constant" if f.min == f.max else ""
            lines.append(f"    {f.path[:50]:<50} {'':>9} {'':>9} {_fmt(_finite(f.min), '.4g'):>11} "
                         f"{_fmt(_finite(f.max), '.4g'):>11}{flag}")
    return "\n".join(lines)
