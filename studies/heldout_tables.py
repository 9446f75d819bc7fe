"""Tables of the held-out study (``studies/heldout.py``) from its rows: Markdown, one function per table."""

from __future__ import annotations

import math

import numpy as np

from tiltlog.metrics import DEFAULT_SKIP_S

__all__ = ["render", "summary", "rig_table", "ident_table", "ident_counts", "broad_tables", "broad_multi_table", "refusals",
           "rules_table"]

#: The replays each row records (``variants``), as (key, what it is): the same tuned file, the same held-out log.
RULES = (("rule", "the rule (tiltlog.sensor_choice)"), ("file_as_is", "the file as is"),
         ("chosen_file_noise", "chosen model, the file's tuned noises"),
         ("chosen_log_noise", "chosen model, the log's starting noises"),
         ("log_own", "the held-out log's own model and starting noises"))


def _f(x: float, nd: int = 3) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{nd}f}"


def _short(err: str) -> str:
    """The error's class and first clause, for a table cell (the full messages are listed below it)."""
    parts = err.split(";")[0].split(":")
    return "refused: " + ": ".join(p.strip() for p in parts[:2])


def _target(ratio: float, limit: float, name: str) -> str:
    if not math.isfinite(ratio):
        return f"{name} n/a"
    return "ok" if ratio <= limit else f"**{name}**"


def refusals(*row_lists: list[dict]) -> str:
    errs = dict.fromkeys(r.get("error") or r.get("identify_error") for rows in row_lists for r in rows)
    errs.pop("", None)
    errs.pop(None, None)
    return "\n".join(f"- {e}" for e in errs) if errs else ""


def rig_table(rows: list[dict]) -> str:
    out = [("| family | rig | tuned on | held out | rec | sensor model | rec on tuning log | rec RMS | paper default | model0 "
            "| tilt | gyro | rec/paper | rec/model0 | targets |"),
           "|---|---|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        a, b = r["rec_deg"] / r["paper_deg"], r["rec_deg"] / r["model0_deg"]
        ok = _target(a, 0.5, "paper") + " " + _target(b, 1.05, "model0")
        if r["error"]:
            ok = _short(r["error"])
        out.append(f"| {r['family']} | {r['rig']} | {r['tuned_on']} | {r['held_out']} | {r['recommended'] or '-'} | "
                   f"{r.get('sensor_used') or '-'} | {_f(r['tuned_rms_deg'])} | {_f(r['rec_deg'])} | {_f(r['paper_deg'])} | {_f(r['model0_deg'])} | {_f(r['tilt_deg'], 2)} | "
                   f"{_f(r['gyro_deg'], 2)} | {_f(a, 2)} | {_f(b, 2)} | {ok} |")
    return "\n".join(out)


def summary(rows: list[dict]) -> str:
    out = [("| family | held-out logs | tuning refused | rec <= 0.5 paper | rec <= 1.05 model0 (of those with both) "
            "| median rec/paper | median rec/model0 | worst rec/paper | worst rec/model0 |"),
           "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for fam in dict.fromkeys(r["family"] for r in rows):
        rs = [r for r in rows if r["family"] == fam]
        a = np.array([r["rec_deg"] / r["paper_deg"] for r in rs])
        b = np.array([r["rec_deg"] / r["model0_deg"] for r in rs])
        n_b = int(np.sum(np.isfinite(b)))
        out.append(f"| {fam} | {len(rs)} | {sum(bool(r['error']) for r in rs)} | {int(np.sum(a <= 0.5))} | "
                   f"{int(np.sum(b <= 1.05))} of {n_b} | {_f(_nanstat(np.nanmedian, a), 2)} | "
                   f"{_f(_nanstat(np.nanmedian, b), 2)} | {_f(_nanstat(np.nanmax, a), 2)} | {_f(_nanstat(np.nanmax, b), 2)} |")
    return "\n".join(out)


def _nanstat(fn, x: np.ndarray) -> float:
    return float(fn(x)) if np.isfinite(x).any() else math.nan


def ident_table(rows: list[dict]) -> str:
    out = [("| rig | motion | family (true) | pure delay s (true) | err [samples] | group delay s (true) | "
            "bandwidth Hz (true) | bw err |"), "|---|---|---|---:|---:|---:|---:|---:|"]
    refused: dict[str, list[str]] = {}
    for r in rows:
        if "kind" not in r:
            refused.setdefault(_short(r["error"]), []).append(f"{r['rig'].split()[0]} {r['motion']}")
            continue
        dn = (r["pure_delay_s"] - r["true_pure_delay_s"]) * r["rate_hz"]
        bw = r["bandwidth_hz"] / r["true_bandwidth_hz"] - 1
        fam = r["kind"] + ("" if r["kind"] == r["true_kind"] else f" (**{r['true_kind']}**)")
        out.append(f"| {r['rig']} | {r['motion']} | {fam} | {r['pure_delay_s']:.3f} ({r['true_pure_delay_s']:.3f}) | "
                   f"{dn:+.1f} | {r['group_delay_s']:.3f} ({r['true_group_delay_s']:.3f}) | "
                   f"{_f(r['bandwidth_hz'], 3)} ({r['true_bandwidth_hz']:.3f}) | {f'{bw:+.0%}' if math.isfinite(bw) else 'n/a'} |")
    if not any("kind" in r for r in rows):
        out = []
    out += [f"\n{msg}: {', '.join(logs)}" for msg, logs in refused.items()]
    out += ["", ident_counts(rows)]
    return "\n".join(out).lstrip("\n")


def _ident_ok(r: dict) -> tuple[bool, bool, bool]:
    """Family right, pure delay within 2 samples, bandwidth within 15 % (the issue's short-log targets)."""
    return (r["kind"] == r["true_kind"], abs(r["pure_delay_s"] - r["true_pure_delay_s"]) * r["rate_hz"] <= 2,
            abs(r["bandwidth_hz"] / r["true_bandwidth_hz"] - 1) <= 0.15)


def ident_counts(rows: list[dict]) -> str:
    """Per true family and in all: how many logs were identified and how many met each target."""
    out = ["| true family | logs | refused | family right | pure delay within 2 samples | bandwidth within 15 % |",
           "|---|---:|---:|---:|---:|---:|"]
    for fam in [*dict.fromkeys(r["true_kind"] for r in rows), "all"]:
        rs = [r for r in rows if fam in ("all", r["true_kind"])]
        oks = [_ident_ok(r) for r in rs if "kind" in r]
        out.append(f"| {fam} | {len(rs)} | {len(rs) - len(oks)} | " + " | ".join(str(sum(o[i] for o in oks)) for i in range(3))
                   + " |")
    return "\n".join(out)


def broad_tables(rows: list[dict], per_log: list[dict]) -> str:
    out = ["| log | duration s | tilt | gyro | paper default | model0 | identify |", "|---|---:|---:|---:|---:|---:|---|"]
    for r in per_log:
        out.append(f"| {r['log']} | {r['duration_s']:.1f} | {_f(r['tilt_deg'], 2)} | {_f(r['gyro_deg'], 2)} | "
                   f"{_f(r['paper_deg'])} | {_f(r['model0_deg'])} | "
                   f"{_short(r['identify_error'])[len('refused: '):] if r['identify_error'] else 'ok'} |")
    out += ["", "| tuned on | held out | rec | rec RMS | better of tilt/gyro | rec/better | target |",
            "|---|---|---|---:|---:|---:|---|"]
    refused = dict.fromkeys(r["tuned_on"] for r in rows if r["error"])
    n_ok = n_run = 0
    for r in rows:
        best = min(r["tilt_deg"], r["gyro_deg"])
        a = r["rec_deg"] / best
        if r["error"]:
            if r["tuned_on"] in refused:
                refused.pop(r["tuned_on"])
                out.append(f"| {r['tuned_on']} | all others | - | n/a | | | {_short(r['error'])} |")
            continue
        tgt = "ok" if a <= 0.5 else "**missed**"
        n_ok += a <= 0.5
        n_run += 1
        out.append(f"| {r['tuned_on']} | {r['held_out']} | {r['recommended'] or '-'} | {_f(r['rec_deg'])} | "
                   f"{_f(best, 2)} | {_f(a, 2)} | {tgt} |")
    out.append(f"\nrec <= 0.5 x the better of tilt and gyro on {n_ok} of {n_run} held-out logs replayed; "
               f"{len(dict.fromkeys(r['tuned_on'] for r in rows if r['error']))} of "
               f"{len(dict.fromkeys(r['tuned_on'] for r in rows))} logs could not be tuned")
    return "\n".join(out)




def broad_multi_table(rows: list[dict]) -> str:
    """BROAD tuned on several logs together (``tiltlog tune A B C``), each held-out log replayed."""
    out = [("| split | tuned on | held out | rec | sensor model | rec RMS | tilt | gyro | paper default | model0 "
            "| rec/better of tilt, gyro | target |"), "|---|---|---|---|---|---:|---:|---:|---:|---:|---:|---|"]
    n_ok = 0
    for r in rows:
        a = r["rec_deg"] / min(r["tilt_deg"], r["gyro_deg"])
        tgt = _short(r["error"]) if r["error"] else ("ok" if a <= 0.5 else "**missed**")
        n_ok += bool(a <= 0.5)
        out.append(f"| {r['split']} | {r['tuned_on'].replace('broad_', '')} | {r['held_out']} | {r['recommended'] or '-'} | "
                   f"{r.get('sensor_used') or '-'} | {_f(r['rec_deg'])} | {_f(r['tilt_deg'], 2)} | {_f(r['gyro_deg'], 2)} | {_f(r['paper_deg'])} | "
                   f"{_f(r['model0_deg'])} | {_f(a, 2)} | {tgt} |")
    out.append(f"\nrec <= 0.5 x the better of tilt and gyro on {n_ok} of {len(rows)} held-out logs")
    return "\n".join(out)


def _variant(r: dict, key: str) -> float:
    if key == "rule":
        return r["rec_deg"]
    v = (r.get("variants") or {}).get(key)
    return math.nan if v is None else float(v)


def rules_table(rows: list[dict]) -> str:
    """The recorded replays of every rig row under each rule of :data:`RULES`, against both targets, and the
    sensor models the rule used."""
    out = [("| family | rule | rec <= 1.05 model0 | median rec/model0 | worst rec/model0 | rec <= 0.5 paper "
            "| worst rec/paper | RMS sum [deg] |"), "|---|---|---:|---:|---:|---:|---:|---:|"]
    tail = []
    for fam in dict.fromkeys(r["family"] for r in rows):
        rs = [r for r in rows if r["family"] == fam and not r["error"]]
        for key, what in RULES:
            x = np.array([_variant(r, key) for r in rs])
            if not np.isfinite(x).any():
                continue
            b = x / np.array([r["model0_deg"] for r in rs])
            a = x / np.array([r["paper_deg"] for r in rs])
            out.append(f"| {fam} | {what} | {int(np.sum(b <= 1.05))} / {len(rs)} | {_f(_nanstat(np.nanmedian, b), 2)} | "
                       f"{_f(_nanstat(np.nanmax, b), 2)} | {int(np.sum(a <= 0.5))} / {len(rs)} | "
                       f"{_f(_nanstat(np.nanmax, a), 2)} | {_f(float(np.nansum(x)), 2)} |")
        used = {}
        for r in rs:
            u = used.setdefault(r.get("sensor_used") or "-", [0, 0])
            u[0] += 1
            u[1] += bool(r["rec_deg"] <= 1.05 * r["model0_deg"])
        tail.append(f"{fam}: sensor model used " + ", ".join(f"{k} {n} (model0 target met on {m})"
                                                             for k, (n, m) in used.items()))
    return "\n".join(out + [""] + tail)


def render(res: dict) -> str:
    """Every table of one study run (the dict ``heldout.py --json`` writes)."""
    d, short = res["duration_s"], res.get("short_s", 20.0)
    parts = [f"## Rigs: tuned on one motion, held out on the others ({d:g} s logs)\n",
             summary(res["rigs"]), "", "Each rule replayed on the same tuned files and held-out logs:\n",
             rules_table(res["rigs"]), "", rig_table(res["rigs"]),
             f"\n## Identification on the independent rig ({d:g} s logs)\n", ident_table(res["identification"]),
             f"\n## Identification on the independent rig ({short:g} s logs)\n", ident_table(res["short_identification"])]
    if res["broad"]:
        parts += ["\n## BROAD: each log tuned in turn, the other five held out\n",
                  broad_tables(res["broad"], res["broad_logs"])]
    if res.get("broad_multi"):
        parts += ["\n## BROAD: tuned on several logs together, held out on the rest\n",
                  broad_multi_table(res["broad_multi"])]
    msgs = refusals(res["rigs"], res["identification"], res["short_identification"], res["broad"], res["broad_logs"])
    if msgs:
        parts += ["\nRefusals, in full:\n", msgs]
    if res.get("commit"):
        parts.append(f"\n(computed at commit {res['commit']})")
    parts.append(f"\n(RMS against the encoder in deg, first {DEFAULT_SKIP_S:g} s skipped; "
                 f"{res.get('elapsed_s', math.nan):.0f} s)")
    return "\n".join(parts)
