"""``report.md`` and ``metrics.json`` content from :class:`~tiltlog.analysis.LogAnalysis` objects.

The error table follows the paper's Tables II-IV: RMS and maximal tilt error against the
encoder, "before" (the raw tilt sensor) and "after" (each method), with the improvement ratio,
plus the -3 dB bandwidth of each estimate (the paper's 0.16 Hz -> 6 Hz claim).
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

from tiltlog.methods import METHODS, REGISTRY, method
from tiltlog.render.words import rate_text

__all__ = ["metrics_dict", "log_metrics", "render_markdown", "METHOD_TITLES"]

#: Each method's one-line title (from the registry).
METHOD_TITLES = {name: m.title for name, m in REGISTRY.items()}

_PARAM_COLUMNS = [
    ("delay_samples", "N", "d"),
    ("beta_rad_s", "beta [rad/s]", ".3g"),
    ("A1_deg2", "A1 [deg^2]", ".3g"),
    ("A2_deg2", "A2 [deg^2]", ".3g"),
    ("q_angle_deg2", "q_angle [deg^2]", ".3g"),
    ("q_bias_dps2", "q_bias [(deg/s)^2]", ".3g"),
    ("gyro_lag_s", "gyro lag [s]", ".3g"),
    ("gyro_range_dps", "gyro range [deg/s]", ".4g"),
]

def _f(x, spec=".3g", none="-") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "inf" if isinstance(x, float) and math.isinf(x) else none
    return format(x, spec)


def identify_dict(analysis) -> dict:
    """The identification as ``identify --json`` prints it (or the params file's ``[identified]``)."""
    return analysis.identify_dict()


def log_metrics(analysis, label: str) -> dict:
    """One entry of ``metrics.json``'s ``logs`` list."""
    return analysis.to_dict(label)


def metrics_dict(analyses: Sequence, labels: Sequence[str]) -> dict:
    """The whole ``metrics.json`` object (its JSON Schema: :mod:`tiltlog.render.schema`)."""
    from tiltlog.render.schema import SCHEMA_VERSION

    return {"schema_version": SCHEMA_VERSION, "logs": [log_metrics(a, lab) for a, lab in zip(analyses, labels)]}


def _error_table(analysis) -> list[str]:
    res = analysis.results
    before = res["tilt"].errors if "tilt" in res else None
    bw_before = res["tilt"].bandwidth if "tilt" in res else None
    lines = [
        "| method | RMS error [deg] | max error [deg] | RMS improvement | -3 dB bandwidth [Hz] |",
        "|---|---:|---:|---:|---:|",
    ]
    for m in METHODS:
        if m not in res:
            continue
        e, b = res[m].errors, res[m].bandwidth
        ratio = "-" if before is None or m == "tilt" or e.rms_deg == 0 else f"{before.rms_deg / e.rms_deg:.1f}x"
        bw = "-" if b is None or not math.isfinite(b.bandwidth_hz) else ((">= " if b.lower_bound else "") + f"{b.bandwidth_hz:.2g}")
        name = f"**{m}**" if m == analysis.recommended else m
        lines.append(f"| {name} — {METHOD_TITLES[m]} | {e.rms_deg:.3f} | {e.max_deg:.3f} | {ratio} | {bw} |")
    band = _excited_band(analysis)
    if band is not None:
        lines += ["", f"Bandwidths are measured inside the band this log's motion excites ({band[0]:.3g}-{band[1]:.3g} Hz): "
                  "\">= top\" where an estimate still tracks there -- no figure from beyond it is a measurement."]
    lines += _transients(analysis)
    if before is not None and analysis.recommended in res:
        after = res[analysis.recommended]
        lines += [
            "",
            f"Before → after (paper's framing, raw tilt → `{analysis.recommended}`): "
            f"RMS {before.rms_deg:.2f}° → {after.errors.rms_deg:.2f}°, "
            f"max {before.max_deg:.2f}° → {after.errors.max_deg:.2f}°; "
            f"bandwidth {_bw(bw_before)} Hz → {_bw(after.bandwidth)} Hz.",
        ]
    return lines


def _excited_band(analysis):
    ident = analysis.identification
    band = getattr(ident, "excited_band_hz", None)
    if band is None and analysis.identified is not None:
        band = analysis.identified.figures.get("excited_band_hz")
    return band


def _transients(analysis) -> list[str]:
    """A line per method whose first 10 % of the evaluation window holds more than half its squared error."""
    from tiltlog.metrics import startup_transient

    log = analysis.log
    out = []
    for m in METHODS:
        r = analysis.results.get(m)
        if r is None or r.errors is None or m == "gyro":
            continue
        tr = startup_transient(r.estimate.theta_deg, log.encoder_deg, analysis.window, 1.0 / log.sample_rate_hz)
        if tr is not None:
            out.append(f"- **start-up transient** in `{m}`: {100 * tr.fraction:.0f} % of its squared error lies in the "
                       f"first 10 % of the evaluation window ({tr.start_s:.1f}-{tr.end_s:.1f} s); over the rest its "
                       f"RMS is {tr.rms_after_deg:.2f}° (shaded orange in the errors figure)")
    return ["", *out] if out else []


def _bw(b) -> str:
    if b is None or not math.isfinite(b.bandwidth_hz):
        return "n/a"
    return (">= " if b.lower_bound else "") + f"{b.bandwidth_hz:.2g}"


def _param_table(analysis) -> list[str]:
    head = "| method | " + " | ".join(c[1] for c in _PARAM_COLUMNS) + " |"
    lines = [head, "|---|" + "---:|" * len(_PARAM_COLUMNS)]
    for m, r in analysis.results.items():
        p = r.params.to_dict()
        cells = [(_f(p[k], spec) if k in method(m).params else "-") for k, _, spec in _PARAM_COLUMNS]
        if m == "model" and analysis.identified is not None:
            cells[0] = f"model ({analysis.identified.delay_samples(analysis.log.sample_rate_hz)} pure)"
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
        if m in analysis.defaults:
            d = analysis.defaults[m].to_dict()
            cells = [(_f(d[k], spec) if k in method(m).params else "-") for k, _, spec in _PARAM_COLUMNS]
            lines.append(f"| {m} (defaults, for comparison) | " + " | ".join(cells) + " |")
    notes = analysis.paramset.notes if analysis.paramset is not None else {}
    shown = [(m, notes[m]) for m in analysis.results if m in notes]
    if shown:
        lines += ["", f"What `tune` noted in {analysis.paramset.source or 'the params file'}:", ""]
        for m, n in shown:
            text = n.get("note") or ("searched parameters ended on their bound: " + n["at_bound"])
            lines.append(f"- `{m}`: {text}")
    return lines


_PROVENANCE_COLUMNS = [("sample_rate_hz", "rate"), *[(k, t.split(" [")[0]) for k, t, _ in _PARAM_COLUMNS],
                       ("gyro_scale", "gyro scale"), ("sensor", "sensor model")]


def _provenance_table(analysis) -> list[str]:
    """Where every value each method ran with came from (the one resolution's origins), and why that candidate."""
    rows = [(m, r.resolved) for m, r in analysis.results.items() if getattr(r, "resolved", None) is not None]
    if not rows:
        return []
    lines = ["Sources: default (tiltlog's), identified (an identification: the file's or this log's own), "
             "tuned (the params file's method table), log (this log's evidence: its rate, its gyro's rail), "
             "flag (given on the command line).", "",
             "| method | ran | " + " | ".join(t for _, t in _PROVENANCE_COLUMNS) + " |",
             "|---|---|" + "---|" * len(_PROVENANCE_COLUMNS)]
    for m, rf in rows:
        cells = [rf.origins[k].source if k in rf.origins else "-" for k, _ in _PROVENANCE_COLUMNS]
        lines.append(f"| {m} | {rf.ran.replace('_', ' ')} | " + " | ".join(cells) + " |")
    chosen = [(m, rf) for m, rf in rows if rf.candidates]
    if chosen:
        lines += ["", "Which values ran, decided on this log's encoder (none of the candidates was tuned on it):", ""]
        lines += [f"- `{m}`: {rf.reason}." for m, rf in chosen]
    return lines


def _loaded(analysis) -> list[str]:
    log = analysis.log
    lines = [
        f"- base rate {rate_text(log.sample_rate_hz)} ({log.sample_rate_hz:.6g}), {log.n_samples} samples, {log.duration_s:.1f} s; "
        f"time source: {log.time_source or '-'}",
    ]
    for name, c in log.channels.items():
        upd = f", updates at {c.update_rate_hz:.3g} Hz" if math.isfinite(c.update_rate_hz) and c.held_fraction > 0.01 else ""
        lines.append(f"- `{name}` from {c.source or '-'} [{c.unit or '-'}]: {c.rate_hz:.4g} Hz{upd}, range {c.min:.1f} .. {c.max:.1f}")
    if log.gyro_saturation_fraction > 0:
        lines.append(f"- gyro saturated on {100 * log.gyro_saturation_fraction:.2f}% of samples (±{log.gyro_saturation_dps:.1f} °/s)")
    if log.warnings:
        lines.append("- warnings:")
        lines += [f"  - {w}" for w in log.warnings]
    if not log.has_encoder:
        lines.append("- **no encoder in this log: the error tables are unavailable**; identification used the gyro")
    lines.append(
        f"- evaluation window: {analysis.window.start_s:.2f} s to {analysis.window.end_s:.2f} s "
        f"(the first {analysis.window.start_s:.2f} s are filter warm-up), the same for every method"
    )
    return lines


_CHOSEN_BY = {
    "held_out": "held-out prediction (blocked cross-validation in time, one-standard-error rule)",
    "bic": "the Bode fits' BIC (no time-domain comparison)",
    "none": "nothing to choose (no frequency response: a pure delay)",
}


def _iv(d: dict, key: str, spec: str, scale: float = 1.0, unit: str = "") -> str:
    """The 90 % interval of ``key`` from ``d["intervals"]`` as ``lo-hi unit``, else '-'."""
    r = (d.get("intervals") or {}).get(key)
    if not r and key == "gyro_scale":       # a params file keeps this one as two scalars
        r = (d.get("gyro_scale_low"), d.get("gyro_scale_high"))
    if not r or r[0] is None or r[1] is None:
        return "-"
    return f"{format(r[0] * scale, spec)}-{format(r[1] * scale, spec)}{unit}"


def _family(d: dict, kind: str) -> str:
    chosen = d.get("family_chosen_by") or ("held_out" if d.get("family_equivalent") else "")
    text = kind.replace("_", " ")
    if chosen:
        text += f", chosen by {_CHOSEN_BY.get(chosen, chosen)}"
    rivals = [k.replace("_", " ") for k in (d.get("family_equivalent") or []) if k != kind]
    if chosen == "held_out" and d.get("family_equivalent") is not None:
        text += ("; as good: " + ", ".join(rivals)) if rivals else "; no other family predicts as well"
    return text


def _delay_lag_warning(d: dict) -> str | None:
    if d.get("delay_lag_warning"):
        return d["delay_lag_warning"]
    return next((f["text"] for f in d.get("findings") or [] if f.get("code") == "sysid.delay_lag_split"), None)


def _identification(analysis) -> list[str]:
    if analysis.identified is None:
        return [
            f"Not identified: {analysis.identify_error}. The `model` method is unavailable, and the "
            "delay-compensating methods ran with **N = 0** (no delay known): their numbers here do not show "
            "what they can do. Identify on a longer log of the same rig and pass it with `--params`."
        ]
    ident = analysis.identified
    fs = analysis.log.sample_rate_hz
    sm = ident.sensor
    d = identify_dict(analysis)
    params = ", ".join(f"{k} = {v:.4g}" for k, v in sm.params().items())
    lag_iv = "; ".join(f"{k} {_iv(d, k, '.4g')}" for k in sm.params() if _iv(d, k, ".4g") != "-") or "-"
    choice = getattr(analysis, "sensor_choice", None)
    src = ""
    if getattr(analysis, "from_params", analysis.identification is None) and analysis.paramset:
        src = f" (from {analysis.paramset.source})"
    band = d.get("excited_band_hz")
    lines = [
        "| quantity | value | 90 % interval |",
        "|---|---|---|",
        f"| sensor model{src} | {sm.kind.replace('_', ' ')}{' (' + params + ')' if params else ''} + pure delay | {lag_iv} |",
        f"| lag family | {_family(d, sm.kind)} | - |",
        "| excited band | " + (f"{band[0]:.3g}-{band[1]:.3g} Hz (coherence significant)" if band else "-") + " | - |",
        f"| pure delay | {1e3 * ident.delay_s:.1f} ms = {ident.delay_samples(fs)} samples | "
        f"{_iv(d, 'delay_s', '.1f', 1e3, ' ms')} |",
        f"| group delay at low frequency | {1e3 * ident.group_delay_s:.1f} ms = {ident.group_delay_samples(fs)} samples "
        f"(what the delay-only filters compensate) | {_iv(d, 'group_delay_s', '.1f', 1e3, ' ms')} |",
        f"| -3 dB bandwidth of the tilt sensor | {sm.bandwidth_hz:.3g} Hz"
        + (" (the model's, beyond the excited band: not measured)" if band and sm.bandwidth_hz > band[1] else "")
        + f" | {_iv(d, 'bandwidth_hz', '.3g', 1.0, ' Hz')} |",
        "| dynamic acceleration | "
        + (f"accelerometer ~{100 * sm.lever_arm_m:.1f} cm from the pivot (r/g = {sm.accel_s2:.3g} s²); "
           "`model` takes it out with the gyro" if sm.accel_s2 > 0 else "not seen")
        + f" | {_iv(d, 'lever_arm_m', '.1f', 100.0, ' cm')} |",
        f"| gyro lag | {1e3 * ident.gyro_lag_s:.1f} ms (`model` compensates it) | {_iv(d, 'gyro_lag_s', '.1f', 1e3, ' ms')} |",
    ]
    if d.get("gyro_scale") is not None:
        what = ("off beyond its interval: `model` divides it out" if ident.gyro_scale != 1.0
                else "1 within its interval: left alone")
        lines.append(f"| gyro scale | {d['gyro_scale']:.4f}x the encoder's rate ({what}) | {_iv(d, 'gyro_scale', '.4f')} |")
    if math.isfinite(ident.gyro_range_dps):
        lines.append(f"| gyro clipping | at ±{ident.gyro_range_dps:.4g} °/s (`model` rebuilds the clipped peaks) | - |")
    if "gyro_bias_dps" in d and d["gyro_bias_dps"] is not None:
        lines.append(f"| gyro bias | {d['gyro_bias_dps']:+.3f} °/s | - |")
    if "quality" in d and d["quality"] is not None:
        lines.append(f"| fit quality | {d['quality']:.3f} | - |")
    if src and not d.get("intervals"):
        lines.append("\nThe params file keeps no intervals but the gyro scale's: `tiltlog identify` on the log shows them.")
    if choice is not None:
        lines.append(f"\n**Sensor model used: {choice.used}** -- {choice.reason}.")
    split = _delay_lag_warning(d)
    if split:
        lines.append(f"\n> **Pure delay or lag?** {split[0].upper() + split[1:]}")
    for w in d.get("warnings", []) or []:
        if w != split:
            lines.append(f"\n> warning: {w}")
    return lines


def _figure_links(figs: Mapping[str, str]) -> list[str]:
    titles = {
        "delay": "Delay: tilt sensor vs encoder (paper Fig. 3)",
        "gyro_drift": "Gyro drift (paper Fig. 4)",
        "bode": "Frequency characteristic of the tilt sensor, Bode fit (paper Fig. 8)",
        "comparison": "Encoder, tilt and the best estimates; the others in small panels (paper Figs. 11-13)",
        "errors": "Error over time per method (a common scale for the best, the others on their own)",
        "gyro_bias": "Estimated gyro bias per method, with the identified bias",
    }
    out = []
    for key, rel in figs.items():
        out += [f"**{titles.get(key, key)}**", "", f"![{titles.get(key, key)}]({rel})", ""]
    return out


def render_markdown(analyses: Sequence, labels: Sequence[str], figures: Sequence[Mapping[str, str]],
                    failed: Mapping[str, str] | None = None, order: Sequence[str] | None = None,
                    page: str | None = None) -> str:
    """The whole ``report.md``; ``failed`` (label -> error) are logs that could not be reported; ``page``:
    the name of the HTML page written beside it (said under the title)."""
    failed = dict(failed or {})
    out = ["# tiltlog report", ""]
    if page:
        out += [f"The same report as one page, with time series that zoom and pan over the whole log: `{page}` "
                "(self-contained: open it from this directory in any browser, offline).", ""]
    if failed:
        out += [f"**{len(failed)} of {len(analyses) + len(failed)} logs could not be reported** "
                "(see [Logs not reported](#logs-not-reported)).", ""]
    if len(analyses) > 1:
        out += ["## Summary across logs", "",
                "| log | recommended | RMS before → after [deg] | max before → after [deg] | bandwidth before → after [Hz] |",
                "|---|---|---:|---:|---:|"]
        for a, lab in zip(analyses, labels):
            r = a.results
            if a.log.has_encoder and "tilt" in r and a.recommended in r:
                b, f = r["tilt"], r[a.recommended]
                out.append(
                    f"| {lab} | {a.recommended} | {b.errors.rms_deg:.2f} → {f.errors.rms_deg:.2f} | "
                    f"{b.errors.max_deg:.2f} → {f.errors.max_deg:.2f} | {_bw(b.bandwidth)} → {_bw(f.bandwidth)} |"
                )
            elif not a.recommended:
                out.append(f"| {lab} | none (gyro unit check failed) | n/a | n/a | n/a |")
            else:
                out.append(f"| {lab} | {a.recommended} | n/a (no encoder) | n/a | n/a |")
        out.append("")
    for a, lab, figs in zip(analyses, labels, figures):
        out += [f"## {lab}", "", "### What was loaded", "", *_loaded(a), "",
                "### Identification", "", *_identification(a), ""]
        out += ["### Parameters used", "", *_param_table(a), ""]
        prov = _provenance_table(a)
        if prov:
            out += ["### Where each value came from", "", *prov, ""]
        out += ["### Errors against the encoder (the paper's Tables II-IV)", ""]
        if a.log.has_encoder:
            out += _error_table(a)
        else:
            out.append("Unavailable: the log has no encoder to measure against.")
        if a.recommended:
            out += ["", f"### Recommendation: `{a.recommended}`", "", f"Because: {a.reason}.", ""]
        else:
            out += ["", "### Recommendation: none", "", f"Because: {a.reason}.", ""]
        out += ["### Figures", "", *_figure_links(figs)]
    if failed:
        out += ["", "## Logs not reported", ""]
        for lab in [x for x in (order or failed) if x in failed]:
            out.append(f"- `{lab}`: {failed[lab]}")
    return "\n".join(out).rstrip() + "\n"
