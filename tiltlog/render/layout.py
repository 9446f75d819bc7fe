"""The file names of a report directory: what a report of some logs may write, and what an earlier one wrote.

Apart from :mod:`tiltlog.render.write` so that a command can check its outputs (that no input is
among them) before any work, without importing matplotlib.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Sequence

__all__ = ["FIGURE_FORMATS", "FIGURE_KEYS", "REPORT_FILES", "slug", "prefixes", "written_before", "report_members"]

#: Figure file formats (``report --format``, ``identify --plot`` by extension).
FIGURE_FORMATS = ("png", "svg", "pdf")

#: The report's own files besides the figures.
REPORT_FILES = ("report.md", "report.html", "metrics.json")

#: Every figure a report can hold, in the order ``report.md`` shows them.
FIGURE_KEYS = ("delay", "gyro_drift", "bode", "comparison", "errors", "gyro_bias")


def slug(label: str) -> str:
    """A file-name-safe short name for a log label."""
    stem = Path(label).name
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", stem).strip("_") or "log"


def prefixes(labels: Sequence[str]) -> list[str]:
    """The figure-name prefix of each log: none for a single log, else its slug (made unique) and ``_``."""
    if len(labels) == 1:
        return [""]
    out, used = [], set()
    for lab in labels:
        base = slug(lab)
        prefix, k = base, 2
        while prefix in used:
            prefix, k = f"{base}_{k}", k + 1
        used.add(prefix)
        out.append(prefix + "_")
    return out


def written_before(out: Path) -> set[str]:
    """The files an earlier ``tiltlog report`` wrote into ``out`` (from its ``metrics.json``).

    Reports since the ``files`` key list them; for older ones the names are rebuilt from the logs
    they list (``<prefix><figure>.png``). Only plain names of tiltlog's own kinds come back.
    """
    try:
        old = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return set()
    if not isinstance(old, dict):
        return set()
    names: set[str] = set()
    if isinstance(old.get("files"), list):
        names = {f for f in old["files"] if isinstance(f, str)}
    elif isinstance(old.get("logs"), list):
        labels = [e.get("log") for e in old["logs"] if isinstance(e, dict) and isinstance(e.get("log"), str)]
        if labels:
            names = {f"{p}{k}.png" for p in prefixes(labels) for k in FIGURE_KEYS}
    exts = tuple(f".{f}" for f in FIGURE_FORMATS)
    return {n for n in names if n == os.path.basename(n) and (n.endswith(exts) or n in REPORT_FILES)}


def report_members(out_dir: str | os.PathLike, labels: Sequence[str]) -> tuple[str, ...]:
    """Every file name a report of ``labels`` into ``out_dir`` may write, replace or remove (as stale).

    For the check that no input is among them (:func:`tiltlog.io.outputs.check_outputs`) before any work.
    """
    mine = {*REPORT_FILES, *(f"{k}.{e}" for k in FIGURE_KEYS for e in FIGURE_FORMATS)}  # one log: no prefix
    for lab in labels:  # several: slug_figure.png, or slug_2_figure.png for a repeated slug
        for j in ["", *(f"_{j}" for j in range(2, len(labels) + 1))]:
            mine |= {f"{slug(lab)}{j}_{k}.{e}" for k in FIGURE_KEYS for e in FIGURE_FORMATS}
    return tuple(sorted(mine | written_before(Path(out_dir))))
