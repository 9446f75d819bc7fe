"""``report.html``: the whole report as one self-contained page whose time series zoom and pan over the whole log.

The page holds ``report.md``'s content (the tables, the identification with its intervals, every
figure, embedded) and, per log, three linked plots drawn by uPlot (vendored, inlined: the page
opens from disk with no network): the angles (encoder, tilt, integrated gyro, every method), the
errors against the encoder and the estimated gyro biases. Their data is
:mod:`tiltlog.render.html_data`'s: every sample of a log up to 10 min at 1 kHz (and of any log
whose samples fit the size bound), else the finest min/max envelope that fits, said on the page.
The page builds coarser envelopes itself and, at each zoom, draws the finest level that fits the
plot's width: dragging into any second of the log shows its samples.

No matplotlib here (the figures come in as bytes) and no file is read but the vendored script.
"""

from __future__ import annotations

import base64
import html
import json
import re
from importlib import resources
from typing import Mapping, Sequence

import numpy as np

from tiltlog.render.html_data import BUDGET_BYTES, FULL_SAMPLES, PackedLog, pack_log

__all__ = ["render_html", "log_series", "markdown_to_html", "UPLOT_VERSION"]

#: The vendored uPlot (``tiltlog/render/vendor/``).
UPLOT_VERSION = "1.6.32"

_TAB = {"tab:blue": "#1f77b4", "tab:orange": "#ff7f0e", "tab:green": "#2ca02c", "tab:red": "#d62728",
        "tab:purple": "#9467bd", "tab:brown": "#8c564b", "tab:pink": "#e377c2", "tab:gray": "#7f7f7f",
        "tab:olive": "#bcbd22", "tab:cyan": "#17becf", "black": "#000000"}
_DASH = {"-": (), "--": (7.0, 4.0), "-.": (7.0, 3.0, 1.5, 3.0), ":": (1.5, 2.5)}


def _dash(ls, lw: float) -> tuple[float, ...]:
    """A matplotlib line style as a canvas dash list (pixels; matplotlib's tuples count in line widths)."""
    if isinstance(ls, tuple):
        return tuple(round(float(x) * max(lw, 1.0), 2) for x in ls[1])
    return _DASH.get(ls, ())


def _look(style, label: str, panel: str, shown: bool, **extra) -> dict:
    return {"label": label, "color": _TAB.get(style.color, style.color), "dash": _dash(style.ls, style.lw),
            "width": float(style.lw), "panel": panel, "shown": shown, **extra}


def log_series(analysis, budget_bytes: int = BUDGET_BYTES, full_samples: int = FULL_SAMPLES) -> PackedLog:
    """The page's series of one analysed log, packed (:func:`~tiltlog.render.html_data.pack_log`).

    Angles: the encoder, the tilt, the integrated gyro (hidden at first: it drifts) and every fused
    method (the best two or three shown, the others in the legend). Errors against the encoder (with
    one): the tilt and every method (the best shown). Gyro biases: every method that estimates one.
    """
    from tiltlog.render.figure_data import best_methods, fused_methods, line_styles

    log = analysis.log
    res = analysis.results
    styles = line_styles(analysis)
    best = set(best_methods(analysis))
    fused = fused_methods(analysis)
    arrays: dict[str, tuple[np.ndarray, np.ndarray | None]] = {}
    looks: dict[str, dict] = {}
    if log.encoder_deg is not None:
        arrays["encoder"] = (log.encoder_deg, None)
        looks["encoder"] = _look(styles["encoder"], "encoder", "angle", True)
    arrays["tilt"] = (log.tilt_deg, None)
    looks["tilt"] = _look(styles["tilt"], "tilt", "angle", True)
    if "gyro" in res:
        arrays["gyro"] = (res["gyro"].estimate.theta_deg, None)
        looks["gyro"] = _look(styles["gyro"], "integrated gyro", "angle", False)
    for m in fused:
        arrays[m] = (res[m].estimate.theta_deg, None)
        looks[m] = _look(styles[m], m, "angle", m in best)
    panels = [("angle", "Angles over the whole log (click a legend entry to show / hide it)")]
    if log.encoder_deg is not None:
        for m in ["tilt", *fused]:
            if m in res:
                arrays[f"err:{m}"] = (res[m].estimate.theta_deg, log.encoder_deg)
                looks[f"err:{m}"] = _look(styles[m], f"{m} - encoder", "error", m in best, derive=(m, "encoder"))
        panels.append(("error", "Error against the encoder"))
    with_bias = [m for m in fused if res[m].estimate.bias_dps is not None]
    for m in with_bias:
        arrays[f"bias:{m}"] = (res[m].estimate.bias_dps, None)
        looks[f"bias:{m}"] = _look(styles[m], f"{m} bias", "bias", True)
    if with_bias:
        panels.append(("bias", "Estimated gyro bias [deg/s]"))
    w = analysis.window
    return pack_log(arrays, looks, t0_s=float(log.t_s[0]), dt_s=1.0 / log.sample_rate_hz, panels=panels,
                    window_s=(w.start_s, w.end_s), budget_bytes=budget_bytes, full_samples=full_samples)


# --- report.md -> HTML (the subset render/markdown.py writes) -------------------------------------------

_INLINE = [
    (re.compile(r"`([^`]+)`"), r"<code>\1</code>"),
    (re.compile(r"\*\*([^*]+)\*\*"), r"<strong>\1</strong>"),
    (re.compile(r"\[([^\]]+)\]\((#[^)\s]+)\)"), r'<a href="\2">\1</a>'),
]
_IMAGE = re.compile(r"^!\[([^\]]*)\]\(([^)]+)\)$")


def _inline(text: str) -> str:
    out = html.escape(text, quote=False)
    for pat, rep in _INLINE:
        out = pat.sub(rep, out)
    return out


def _anchor(title: str) -> str:
    return re.sub(r"[^a-z0-9 -]", "", title.lower()).strip().replace(" ", "-")


def markdown_to_html(text: str, image, after_figures=None) -> str:
    """The HTML of ``report.md`` (headings, tables, lists, quotes, paragraphs, emphasis, code, images).

    ``image(src, alt) -> str`` gives an image's HTML (an embedded figure); ``after_figures(k) -> str``
    what goes under the ``k``-th "Figures" heading (a log's interactive plots, before its figures).
    """
    lines = text.splitlines()
    out: list[str] = []
    i = 0
    n_figures = 0
    while i < len(lines):
        line = lines[i]
        if not line.strip():
            i += 1
            continue
        m = re.match(r"^(#{1,4}) (.*)$", line)
        if m:
            level, title = len(m.group(1)), m.group(2)
            out.append(f'<h{level} id="{_anchor(title)}">{_inline(title)}</h{level}>')
            if title == "Figures" and after_figures is not None:
                out.append(after_figures(n_figures))
                n_figures += 1
            i += 1
            continue
        if line.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                rows.append([c.strip() for c in lines[i].strip().strip("|").split("|")])
                i += 1
            head, body = rows[0], [r for r in rows[2:]]
            aligns = ["right" if c.endswith(":") else "left" for c in rows[1]] if len(rows) > 1 else []
            cell = lambda tag, c, k: (f'<{tag} style="text-align:{aligns[k] if k < len(aligns) else "left"}">'
                                      f"{_inline(c)}</{tag}>")
            out.append("<table><thead><tr>" + "".join(cell("th", c, k) for k, c in enumerate(head)) + "</tr></thead>"
                       "<tbody>" + "".join("<tr>" + "".join(cell("td", c, k) for k, c in enumerate(r)) + "</tr>"
                                           for r in body) + "</tbody></table>")
            continue
        if re.match(r"^\s*- ", line):
            items: list[tuple[int, str]] = []
            while i < len(lines) and re.match(r"^\s*- ", lines[i]):
                depth = (len(lines[i]) - len(lines[i].lstrip())) // 2
                items.append((depth, lines[i].strip()[2:]))
                i += 1
            html_list, open_depth = [], -1
            for depth, item in items:
                while open_depth < depth:
                    html_list.append("<ul>")
                    open_depth += 1
                while open_depth > depth:
                    html_list.append("</ul>")
                    open_depth -= 1
                html_list.append(f"<li>{_inline(item)}</li>")
            html_list += ["</ul>"] * (open_depth + 1)
            out.append("".join(html_list))
            continue
        if line.startswith(">"):
            quote = []
            while i < len(lines) and lines[i].startswith(">"):
                quote.append(lines[i][1:].strip())
                i += 1
            out.append(f"<blockquote>{_inline(' '.join(quote))}</blockquote>")
            continue
        m = _IMAGE.match(line.strip())
        if m:
            alt, src = m.group(1), m.group(2)
            out.append(image(src, alt))
            i += 1
            continue
        para = []
        while i < len(lines) and lines[i].strip() and not re.match(r"^(#|\||>|\s*- |!\[)", lines[i]):
            para.append(lines[i].strip())
            i += 1
        out.append(f"<p>{_inline(' '.join(para))}</p>")
    return "\n".join(out)


# --- the page --------------------------------------------------------------------------------------------

_MIME = {"png": "image/png", "svg": "image/svg+xml"}


def _vendor(name: str) -> str:
    return resources.files("tiltlog.render").joinpath("vendor", name).read_text(encoding="utf-8")


def _page_asset(name: str) -> str:
    return resources.files("tiltlog.render").joinpath(name).read_text(encoding="utf-8")


def render_html(markdown_text: str, figures: Sequence[Mapping[str, str]], figure_bytes: Mapping[str, bytes],
                packed: Sequence[PackedLog], labels: Sequence[str]) -> str:
    """The whole page: ``report.md``'s ``markdown_text`` with its figures embedded, and the zoomable plots.

    Parameters
    ----------
    markdown_text : str
        ``report.md``.
    figures : sequence of mapping
        Per log, figure key -> file name (as ``report.md`` links them).
    figure_bytes : mapping
        File name -> the figure's bytes (PNG or SVG are embedded; a PDF is linked, the browser has no
        inline PDF image).
    packed : sequence of PackedLog
        Per log, its series (:func:`log_series`).
    labels : sequence of str
        The logs' labels.
    """
    def image(src: str, alt: str) -> str:
        ext = src.rsplit(".", 1)[-1].lower()
        data = figure_bytes.get(src)
        if data is None or ext not in _MIME:
            return f'<p><a href="{html.escape(src)}">{html.escape(alt)} ({html.escape(src)})</a></p>'
        b64 = base64.b64encode(data).decode("ascii")
        return (f'<figure><img alt="{html.escape(alt)}" src="data:{_MIME[ext]};base64,{b64}">'
                f"<figcaption>{html.escape(alt)}</figcaption></figure>")

    def before(k: int) -> str:
        if k >= len(packed):
            return ""
        p = packed[k]
        return (f'<section class="zoom" data-log="{k}"><h4>Zoom and pan over the whole log</h4>'
                f'<p class="how">Drag across a plot to zoom into that span; the mouse wheel zooms around the pointer, '
                f"shift + wheel (or the arrows) pans; a double click shows the whole log again. The three plots move "
                f"together; the legend under each shows the values at the pointer. Finest resolution: "
                f'{html.escape(p.resolution_words)}.</p><div class="controls"></div><div class="plots"></div></section>')

    body = markdown_to_html(markdown_text, image, before)
    data = json.dumps({"logs": [p.to_dict() for p in packed], "labels": list(labels)}, separators=(",", ":"),
                      allow_nan=False)
    return "\n".join([
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>tiltlog report: {html.escape(', '.join(labels))}</title>",
        f"<style>{_vendor('uPlot.min.css')}</style>", f"<style>{_page_asset('report_page.css')}</style>",
        "</head><body><main>", body, "</main>",
        f'<script type="application/json" id="tiltlog-data">{_script_safe(data)}</script>',
        f"<!-- uPlot {UPLOT_VERSION}, MIT licence (c) Leon Sorokin: https://github.com/leeoniya/uPlot -->",
        f"<script>{_vendor('uPlot.iife.min.js')}</script>", f"<script>{_page_asset('report_page.js')}</script>",
        "</body></html>", ""])


def _script_safe(text: str) -> str:
    """JSON inside a ``<script>`` element: no ``</`` that would end it."""
    return text.replace("</", "<\\/")
