"""How a survey reads: ``survey.md`` and what ``tiltlog survey`` prints.

Takes a :class:`~tiltlog.population.run.SurveyResult`; reads no file.
"""

from __future__ import annotations

import math
import os
from collections import Counter

__all__ = ["survey_markdown", "survey_summary", "progress_line", "FULL_TABLE_MAX_LOGS"]

#: ``survey.md`` lists every log's row up to this many logs (beyond: ``survey.csv`` has them).
FULL_TABLE_MAX_LOGS = 100


def _g(x, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return str(x)


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _unit(u: str) -> str:
    return f" {u}" if u else ""


def survey_summary(result) -> list[str]:
    """The lines ``tiltlog survey`` prints at the end (counts, then each out-of-family unit)."""
    n, failed = len(result.rows), len(result.failed)
    ood = result.out_of_family_logs()
    lines = [(f"{n} log{'s' if n != 1 else ''} surveyed ({result.reused} from an earlier run), {failed} failed, "
              f"{len(ood)} out of family")]
    for o in result.outliers:
        lines.append(f"  out of family: {o.describe()}")
    for r in result.failed:
        lines.append(f"  failed: {r.log}: {r.error}")
    return lines


def progress_line(progress, row=None, width: int = 24) -> str:
    """``[#######.......] 57/200 logs, 2 failed, ~1 min 12 s left`` (and the log just finished, when given)."""
    total = max(progress.total, 1)
    filled = int(round(width * progress.finished / total))
    left = progress.seconds_left()
    eta = "" if left is None else f", ~{_duration(left)} left"
    tail = "" if row is None else f": {os.path.basename(row.log)}{' (failed)' if row.error else ''}"
    return (f"[{'#' * filled}{'.' * (width - filled)}] {progress.finished}/{progress.total} logs, "
            f"{progress.failed} failed{eta}{tail}")


def _duration(s: float) -> str:
    s = max(0.0, s)
    if s < 60:
        return f"{s:.0f} s"
    m, sec = divmod(int(round(s)), 60)
    if m < 60:
        return f"{m} min {sec:02d} s"
    h, m = divmod(m, 60)
    return f"{h} h {m:02d} min"


def survey_markdown(result, *, params: str | None = None, figure: str | None = "survey.png") -> str:
    """``survey.md``: the counts, the rule, the out-of-family units, each figure's spread, the failed logs."""
    n, failed = len(result.rows), result.failed
    out = ["# tiltlog survey", ""]
    out.append(f"{n} log{'s' if n != 1 else ''}; {n - len(failed)} analysed, {len(failed)} failed"
               + (f", {result.reused} taken from an earlier run of the same survey" if result.reused else "") + ".")
    if params:
        out.append(f"Every log analysed with the params file `{params}`.")
    out += ["", f"**Out of family** (the rule): {result.rule.describe()}.", ""]
    ood = result.out_of_family_logs()
    if result.outliers:
        out += [f"{len(ood)} unit{'s' if len(ood) != 1 else ''} out of family:", "",
                "| log | figure | value (90 % interval) | family's band | z |", "|---|---|---|---|---:|"]
        for o in result.outliers:
            iv = "" if o.interval is None else f" ({_g(o.interval[0])}..{_g(o.interval[1])})"
            out.append(f"| {_cell(o.log)} | {o.figure.label} | {_g(o.value)}{iv}{_unit(o.figure.unit)} | "
                       f"{_g(o.band[0])}..{_g(o.band[1])}{_unit(o.figure.unit)} | {o.z:+.1f} |")
    else:
        out.append("No unit is out of family.")
    out += ["", "## The population", "",
            "| figure | logs | median | spread (1.4826 MAD, floored) | family's band | min | max |",
            "|---|---:|---:|---:|---|---:|---:|"]
    for s in result.summaries:
        u = _unit(s.figure.unit)
        band = f"{_g(s.band[0])}..{_g(s.band[1])}{u}" if s.judged else f"not judged (< {result.rule.min_logs} logs)"
        out.append(f"| {s.figure.label}{u and f' ({s.figure.unit})'} | {s.n} | {_g(s.median)} | {_g(s.spread)} | "
                   f"{band} | {_g(s.minimum)} | {_g(s.maximum)} |")
    ok = [r for r in result.rows if not r.error]
    fam = Counter(r.family for r in ok if r.family)
    rec = Counter(r.recommended for r in ok if r.recommended)
    if fam:
        out += ["", "Sensor model family: " + ", ".join(f"{k} {v}" for k, v in fam.most_common()) + "."]
    if rec:
        out.append("Recommended method: " + ", ".join(f"{k} {v}" for k, v in rec.most_common()) + ".")
    blocked = [r for r in ok if not r.recommended]
    if blocked:
        out.append(f"Nothing recommended on {len(blocked)} log{'s' if len(blocked) != 1 else ''} (see their findings).")
    if figure:
        out += ["", f"![each figure over the population]({figure})", "",
                ("Each panel: every log's value with its 90 % interval (sorted), the family's band shaded, "
                 "out-of-family units in red; at the right the distribution.")]
    if failed:
        out += ["", "## Logs that could not be analysed", "", "| log | error |", "|---|---|"]
        out += [f"| {_cell(r.log)} | {_cell(r.error)} |" for r in failed]
    if n <= FULL_TABLE_MAX_LOGS:
        out += ["", "## Every log", "",
                ("| log | pure delay (s) | group delay (s) | bandwidth (Hz) | family | gyro bias (deg/s) | gyro scale "
                 "| tilt noise (deg) | recommended | RMS (deg) | findings |"),
                "|---|---:|---:|---:|---|---:|---:|---:|---|---:|---|"]
        for r in result.rows:
            if r.error:
                out.append(f"| {_cell(r.log)} | | | | | | | | | | error: {_cell(r.error)} |")
                continue
            out.append(f"| {_cell(r.log)} | {_g(r.delay_s)} | {_g(r.group_delay_s)} | {_g(r.bandwidth_hz)} | "
                       f"{r.family or '–'} | {_g(r.gyro_bias_dps)} | {_g(r.gyro_scale)} | {_g(r.tilt_noise_deg)} | "
                       f"{r.recommended or '–'} | {_g(r.recommended_rms_deg)} | {_cell(r.findings)} |")
    else:
        out += ["", f"Every log's row is in `survey.csv` / `survey.parquet` ({n} rows)."]
    return "\n".join(out) + "\n"
