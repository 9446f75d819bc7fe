"""Write a report directory: ``report.md``, ``metrics.json`` and the PNG figures, all at once.

The files are written into a staging directory that then replaces the report directory in one
rename (:func:`tiltlog.io.swapdir.replace_directory`, under the directory's lock): a run that fails
or is killed leaves the old report complete, two runs never mix.

matplotlib is imported only to draw a figure that was not drawn elsewhere (the report's figure
workers hand their bytes in): writing a report of figures already drawn does not need it.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path
from typing import Callable, Mapping, Sequence

from tiltlog.io.atomic import atomic_write
from tiltlog.io.swapdir import replace_directory
from tiltlog.render.layout import FIGURE_FORMATS, FIGURE_KEYS, prefixes as _prefixes, report_members, slug
from tiltlog.render.layout import written_before as _written_before
from tiltlog.render.figure_data import figure_keys, figure_specs
from tiltlog.render.markdown import metrics_dict, render_markdown

__all__ = [
    "write_report", "report_members", "FIGURE_KEYS", "write_json", "write_figure", "render_png", "render_figure",
    "render_spec", "figure_makers", "FIGURE_FORMATS", "slug",
]


def render_png(fig, dpi: int = 110) -> bytes:
    """A matplotlib figure as PNG bytes."""
    return render_figure(fig, "png", dpi)


def render_figure(fig, fmt: str = "png", dpi: int = 110) -> bytes:
    """A matplotlib figure as ``fmt`` bytes (one of :data:`FIGURE_FORMATS`; no dates in svg/pdf: reproducible)."""
    buf = io.BytesIO()
    if fmt == "png":
        # zlib level 1: a quarter faster than the default 6 for ~15 % larger files
        fig.savefig(buf, format="png", dpi=dpi, pil_kwargs={"compress_level": 1})
    elif fmt == "svg":
        import matplotlib

        with matplotlib.rc_context({"svg.hashsalt": "tiltlog"}):  # fixed element ids: the same bytes each time
            fig.savefig(buf, format="svg", metadata={"Date": None})
    elif fmt == "pdf":
        fig.savefig(buf, format="pdf", metadata={"CreationDate": None, "ModDate": None})
    else:
        raise ValueError(f"figure format {fmt!r}: choose {', '.join(FIGURE_FORMATS)}")
    return buf.getvalue()


def write_figure(fig, path: str | os.PathLike, dpi: int = 110) -> None:
    """Save a matplotlib figure atomically, format by extension (.png, .svg, .pdf; else PNG)."""
    ext = Path(path).suffix.lower().lstrip(".")
    data = render_figure(fig, ext if ext in FIGURE_FORMATS else "png", dpi)
    with atomic_write(path, "wb") as f:
        f.write(data)


def write_json(obj, path: str | os.PathLike) -> None:
    """Write ``obj`` as indented JSON atomically (NaN is not allowed: use None)."""
    text = json.dumps(obj, indent=2, allow_nan=False)
    with atomic_write(path) as f:
        f.write(text + "\n")


def figure_makers(analysis) -> dict[str, Callable[[], object]]:
    """The report's figures of one analysis, by key, in the order ``report.md`` shows them.

    Each value draws its figure when called (``bode`` only with a Bode fit, ``errors`` only with an
    encoder; see :func:`tiltlog.render.figure_data.figure_keys`).
    """
    def maker(key):
        return lambda: _draw(key, figure_specs(analysis, (key,))[key])

    return {k: maker(k) for k in figure_keys(analysis)}


def _draw(key: str, data):
    from tiltlog.render.figures import draw_figure  # matplotlib: imported when a figure is drawn

    return draw_figure(key, data)


def render_spec(key: str, data, fmt: str = "png") -> bytes:
    """Figure ``key`` drawn from its spec (:func:`tiltlog.render.figure_data.figure_specs`) as ``fmt`` bytes."""
    return render_figure(_draw(key, data), fmt)


def _figures_for(analysis, out_dir: Path, prefix: str, rendered: Mapping[str, bytes], fmt: str,
                 written: dict[str, bytes] | None = None) -> dict[str, str]:
    out = {}
    for key, make in figure_makers(analysis).items():
        name = f"{prefix}{key}.{fmt}"
        data = rendered.get(key)
        if data is None:
            data = render_figure(make(), fmt)
        with atomic_write(out_dir / name, "wb") as f:
            f.write(data)
        if written is not None:
            written[name] = data
        out[key] = name
    return out


def write_report(
    analyses: Sequence,
    labels: Sequence[str],
    out_dir: str | os.PathLike,
    progress: Callable[[str], None] | None = None,
    rendered: Sequence[Mapping[str, bytes]] | None = None,
    failed: Mapping[str, str] | None = None,
    order: Sequence[str] | None = None,
    fmt: str = "png",
    html: bool = True,
    packed: Sequence | None = None,
    warn: Callable[[str], None] | None = None,
) -> dict:
    """Write the report of ``analyses`` (one per log, labelled by ``labels``) into ``out_dir``.

    Returns the ``metrics.json`` object. Figures are named ``<log>_<figure>.png`` (no prefix for a
    single log) and linked relatively from ``report.md``. ``rendered`` (one mapping per analysis,
    figure key -> PNG bytes, see :func:`render_spec`) holds figures already drawn elsewhere;
    the others are drawn here. ``failed`` (label -> one-line error) are the logs that could not be
    reported: they get their error in ``report.md`` and in ``metrics.json``'s ``failed`` list
    (``order``: every label in command-line order, for the summary). ``fmt`` is the figures' format
    (:data:`FIGURE_FORMATS`). ``html``: also ``report.html``, the whole report as one self-contained
    page with zoomable time series (:mod:`tiltlog.render.html`), written just before ``report.md``;
    ``packed``: its series, one :class:`~tiltlog.render.html_data.PackedLog` per analysis, when already
    packed (:func:`tiltlog.render.html.log_series`; else packed here).

    The directory changes all at once (:func:`tiltlog.io.swapdir.replace_directory`): the files an
    earlier report wrote here (listed in its ``metrics.json``) are replaced, or gone when this one
    does not write them; every other file in the directory is kept as it is. Where the directory
    cannot be swapped (a mount point, the current directory, one holding a subdirectory of yours),
    the files are renamed in one after the other, ``report.md`` last, and ``warn`` is told why.

    Raises
    ------
    tiltlog.io.swapdir.DirectoryBusy
        Another run is writing the directory (its lock is held).
    """
    if fmt not in FIGURE_FORMATS:
        raise ValueError(f"figure format {fmt!r}: choose {', '.join(FIGURE_FORMATS)}")
    out = Path(out_dir)
    failed = dict(failed or {})
    rendered = list(rendered) if rendered is not None else [{} for _ in analyses]
    with replace_directory(out, owned=_written_before(out), last=["report.html", "report.md"]) as staged:
        if staged.in_place and warn is not None:
            warn(f"{out_dir}: the report's files are renamed in one at a time, not swapped in at once "
                 f"({staged.in_place})")
        stage = staged.path
        figures = []
        figure_bytes: dict[str, bytes] | None = {} if html else None
        for a, lab, pngs, prefix in zip(analyses, labels, rendered, _prefixes(labels)):
            if progress:
                progress(f"drawing figures for {lab}")
            figures.append(_figures_for(a, stage, prefix, pngs, fmt, figure_bytes))
        metrics = metrics_dict(analyses, labels)
        if failed:
            metrics["failed"] = [{"log": lab, "error": msg} for lab, msg in failed.items()]
        own = {"metrics.json", "report.md"} | ({"report.html"} if html else set())
        metrics["files"] = sorted({name for figs in figures for name in figs.values()} | own)
        write_json(metrics, stage / "metrics.json")
        text = render_markdown(analyses, labels, figures, failed=failed, order=order,
                               page="report.html" if html else None)
        if html:
            from tiltlog.render.html import log_series, render_html

            if progress:
                progress("writing report.html")
            if packed is None:
                packed = [log_series(a) for a in analyses]
            # the page holds report.md's content without report.md's pointer to the page
            page = render_html(render_markdown(analyses, labels, figures, failed=failed, order=order), figures,
                               figure_bytes or {}, packed, labels)
            with atomic_write(stage / "report.html") as f:
                f.write(page)
        with atomic_write(stage / "report.md") as f:
            f.write(text)
    return metrics
