"""Write a report directory: ``report.md``, ``metrics.json`` and the PNG figures, each atomically."""

from __future__ import annotations

import io
import json
import os
import re
from pathlib import Path
from typing import Callable, Sequence

from tiltlog.io.atomic import atomic_write
from tiltlog.report.figures import plot_comparison, plot_delay, plot_errors, plot_gyro_drift
from tiltlog.report.markdown import metrics_dict, render_markdown

__all__ = ["write_report", "write_json", "write_figure", "slug"]


def slug(label: str) -> str:
    """A file-name-safe short name for a log label."""
    stem = Path(label).name
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", stem).strip("_") or "log"


def write_figure(fig, path: str | os.PathLike, dpi: int = 110) -> None:
    """Save a matplotlib figure as PNG atomically."""
    buf = io.BytesIO()
    # zlib level 1: a quarter faster than the default 6 for ~15 % larger files
    fig.savefig(buf, format="png", dpi=dpi, pil_kwargs={"compress_level": 1})
    with atomic_write(path, "wb") as f:
        f.write(buf.getvalue())


def write_json(obj, path: str | os.PathLike) -> None:
    """Write ``obj`` as indented JSON atomically (NaN is not allowed: use None)."""
    text = json.dumps(obj, indent=2, allow_nan=False)
    with atomic_write(path) as f:
        f.write(text + "\n")


def _figures_for(analysis, out_dir: Path, prefix: str) -> dict[str, str]:
    from tiltlog.report.bode_plot import plot_bode

    makers = [("delay", plot_delay), ("gyro_drift", plot_gyro_drift)]
    if analysis.identification is not None and getattr(analysis.identification, "fit", None) is not None:
        makers.append(("bode", lambda a: plot_bode(a.identification)))
    makers.append(("comparison", plot_comparison))
    if analysis.log.has_encoder:
        makers.append(("errors", plot_errors))
    out = {}
    for key, make in makers:
        name = f"{prefix}{key}.png"
        write_figure(make(analysis), out_dir / name)
        out[key] = name
    return out


def write_report(
    analyses: Sequence,
    labels: Sequence[str],
    out_dir: str | os.PathLike,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Write the report of ``analyses`` (one per log, labelled by ``labels``) into ``out_dir``.

    Returns the ``metrics.json`` object. Figures are named ``<log>_<figure>.png`` (no prefix for a
    single log) and linked relatively from ``report.md``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures = []
    used: set[str] = set()
    for a, lab in zip(analyses, labels):
        if len(analyses) == 1:
            prefix = ""
        else:
            base = slug(lab)
            prefix, k = base, 2
            while prefix in used:
                prefix, k = f"{base}_{k}", k + 1
            used.add(prefix)
            prefix += "_"
        if progress:
            progress(f"drawing figures for {lab}")
        figures.append(_figures_for(a, out, prefix))
    metrics = metrics_dict(analyses, labels)
    write_json(metrics, out / "metrics.json")
    with atomic_write(out / "report.md") as f:
        f.write(render_markdown(analyses, labels, figures))
    return metrics
