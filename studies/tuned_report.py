"""Does tuning reach the report, and does it help on the next log? (issue 21 item 2)

    python studies/tuned_report.py [--json FILE] [--md FILE] [--only TEXT] [--duration-s 40]

Per case: tune on one log of a rig (``tiltlog.tune``: identify the tuning log, search every method, write the params
file as text and read it back), then on a **held-out** log of the same rig (another motion, or another BROAD run):

* ``report``: ``report --params``'s recommended method and its RMS (:func:`tiltlog.analysis.analyse`, the one
  resolution: the tuned values, on the file's or the log's own sensor model, or the untuned defaults, decided on the
  held-out log's encoder);
* ``fuse``: ``fuse --params --method <that method>`` (:func:`tiltlog.analysis.fuse_log`; the same resolution, so
  equal to ``report`` -- item 1's test, measured here on every case);
* ``as_is``: the tuned file's recommended method run as the file is (its sensor model, its tuned table: what
  ``fuse --params`` ran before issue 21, and what a log without an encoder gets);
* ``default``: the best fused method with the untuned CLI defaults (``report`` without ``--params``) and which;
* ``start``: the file's recommended method with ``tune``'s data-driven starting values computed on the held-out log
  itself (its own identification), and with the rule "not worse than the defaults" applied (``start_rule``).

Targets (issue 21): ``report <= 1.0 x default`` in every case; ``report <= 1.05 x fuse``; the median gain of tuning
over the defaults (``default / report`` and ``default / as_is``). Cases: ``tiltlog simulate`` rigs (S*, the user's
rig U1 of the issue: first-order 0.4 Hz, 0.2 s), the independent rig model (``indep_rig.py``, its own physics), and
BROAD (``/work/shared/data/broad``). A subset, for a loaded 2-core machine: one tuning motion per rig, 40 s logs.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import indep_rig  # noqa: E402

from tiltlog.analysis import analyse, fuse_log, run_one  # noqa: E402
from tiltlog.errors import TiltlogError  # noqa: E402
from tiltlog.filters import FUSED_METHODS  # noqa: E402
from tiltlog.io import load_log  # noqa: E402
from tiltlog.metrics import DEFAULT_SKIP_S, evaluation_window  # noqa: E402
from tiltlog.paramset import ParamSet  # noqa: E402
from tiltlog.sysid.identify import identify  # noqa: E402
from tiltlog.tune import cli_default_start, identify_for_tuning, method_start, starting_params, tune  # noqa: E402

BROAD_DIR = Path("/work/shared/data/broad")
#: tiltlog simulate rigs (RigConfig fields): name -> (options, tuning motion, held-out motions)
SIM_CASES = {
    "U1 user's rig: 1st order 0.4 Hz, 0.2 s": (dict(tilt_filter="first_order", tilt_bandwidth_hz=0.4,
                                                    tilt_delay_s=0.2), "fast", ("swing", "one-direction")),
    "S1 default (MA 0.6 s, 0.2 s)": ({}, "swing", ("fast", "one-direction")),
    "S2 1st order 0.16 Hz, 0.1 s": (dict(tilt_filter="first_order", tilt_bandwidth_hz=0.16, tilt_delay_s=0.1),
                                    "one-direction", ("swing", "fast")),
    "S4 1st order 0.5 Hz, 0.4 s, noisy": (dict(tilt_filter="first_order", tilt_bandwidth_hz=0.5, tilt_delay_s=0.4,
                                               tilt_noise_deg=0.3, gyro_noise_dps=0.4), "fast", ("swing",)),
    "S5 MA 0.3 s, 0.05 s, gyro +-40, 200 Hz": (dict(tilt_window_s=0.3, tilt_delay_s=0.05, tilt_rate_hz=50.0,
                                                    gyro_range_dps=40.0, gyro_rate_hz=200.0, encoder_rate_hz=200.0,
                                                    truth_rate_hz=200.0), "swing", ("fast",)),
}
#: independent rigs (index into indep_rig.RIGS) -> (tuning motion, held-out motions)
INDEP_CASES = {0: ("fast", ("swing", "mixed")), 1: ("mixed", ("one-direction", "fast"))}
#: BROAD: tuning log -> held-out logs
BROAD_CASES = {"broad_01_y.csv": ("broad_04_x.csv", "broad_06_x.csv"), "broad_05_x.csv": ("broad_07_x.csv",)}


def _load(path: Path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_log(path)


def _sim(opts: dict, motion: str, seed: int, duration_s: float, d: Path) -> Path:
    from tiltlog.simulate import RigConfig, simulate

    p = d / f"sim_{seed}_{motion}.csv"
    simulate(RigConfig(profile=motion, duration_s=duration_s, seed=seed, **opts)).write(p, "csv")
    return p


def _indep(i: int, motion: str, seed: int, duration_s: float, d: Path) -> Path:
    p = d / f"indep_{i}_{motion}.csv"
    indep_rig.write_csv(p, indep_rig.record(indep_rig.RIGS[i], motion, duration_s, seed))
    return p


def cases(duration_s: float, d: Path, only: str = ""):
    """Yield ``(family, rig, tuned_on, tuning Path, {held-out name: Path})``."""
    for k, (name, (opts, tm, held)) in enumerate(SIM_CASES.items()):
        if only in name:
            yield ("simulate", name, tm, _sim(opts, tm, 100 * k + 1, duration_s, d),
                   {m: _sim(opts, m, 100 * k + 2 + j, duration_s, d) for j, m in enumerate(held)})
    for i, (tm, held) in INDEP_CASES.items():
        name = indep_rig.RIGS[i].name
        if only in name:
            yield ("indep", name, tm, _indep(i, tm, 1000 + 100 * i, duration_s, d),
                   {m: _indep(i, m, 1001 + 100 * i + j, duration_s, d) for j, m in enumerate(held)})
    if BROAD_DIR.is_dir():
        for tl, held in BROAD_CASES.items():
            if only in "broad " + tl:
                yield "broad", "BROAD", tl, BROAD_DIR / tl, {h: BROAD_DIR / h for h in held}


def _rms(result) -> float:
    return float(result.errors.rms_deg)


def held_out_row(h, ps: ParamSet, skip_s: float = DEFAULT_SKIP_S) -> dict:
    """One held-out log: report, fuse, the file as is, the best untuned default, the data-driven start."""
    window = evaluation_window(h.n_samples, h.sample_rate_hz, skip_s)
    t0 = time.perf_counter()
    rep = analyse(h, paramset=ps, skip_s=skip_s)
    t_report = time.perf_counter() - t0
    rec = rep.recommended
    report = _rms(rep.results[rec])
    fuse = _rms(fuse_log(h, method=rec, paramset=ps, skip_s=skip_s).result)
    as_is = _rms(run_one(ps.recommended, h, ps.identified, ps, window=window, with_bandwidth=False))
    plain = analyse(h, skip_s=skip_s)
    fused = [m for m in FUSED_METHODS if m in plain.results]
    best = min(fused, key=lambda m: _rms(plain.results[m]))
    start = start_rule = math.nan
    try:
        own = identify(h).summary()
        st = method_start(starting_params(h, own), ps.recommended, h, own)
        df = cli_default_start(ps.recommended, h, own)
        a = _rms(run_one(ps.recommended, h, own, ParamSet(methods={ps.recommended: st}), window=window,
                         with_bandwidth=False))
        b = _rms(run_one(ps.recommended, h, own, ParamSet(methods={ps.recommended: df}), window=window,
                         with_bandwidth=False))
        start, start_rule = a, min(a, b)
    except TiltlogError:
        pass
    return {"file_recommends": ps.recommended, "report_method": rec, "report_deg": report,
            "ran": rep.results[rec].resolved.ran, "fuse_deg": fuse, "as_is_deg": as_is,
            "default_method": best, "default_deg": _rms(plain.results[best]),
            "default_same_method_deg": _rms(plain.results[ps.recommended]) if ps.recommended in plain.results
            else math.nan,
            "start_deg": start, "start_rule_deg": start_rule,
            "sensor_used": rep.sensor_choice.used if rep.sensor_choice is not None else "",
            "report_s": t_report}


def run_study(duration_s: float, only: str = "") -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for family, rig, tm, tpath, held in cases(duration_s, d, only):
            t0 = time.perf_counter()
            log = _load(tpath)
            try:
                result = tune([log], identify_for_tuning([log]))
            except TiltlogError as exc:
                print(f"{rig} tuned on {tm}: refused ({exc})", file=sys.stderr)
                continue
            ps = ParamSet.from_tables(result.paramset().to_tables(), source="tuned.toml")
            t_tune = time.perf_counter() - t0
            for hname, hpath in held.items():
                try:
                    row = held_out_row(_load(hpath), ps)
                except TiltlogError as exc:
                    print(f"{rig} held out {hname}: {exc}", file=sys.stderr)
                    continue
                row.update(family=family, rig=rig, tuned_on=tm, held_out=hname, tune_s=t_tune,
                           start_from={m: t.start_from for m, t in result.methods.items()})
                rows.append(row)
                print(f"{rig} {tm} -> {hname}: report {row['report_method']} {row['report_deg']:.3f}, "
                      f"default {row['default_method']} {row['default_deg']:.3f}", file=sys.stderr)
    return rows


def _f(x, nd=3):
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{nd}f}"


def render(rows: list[dict], load: str = "") -> str:
    head = ("| family | rig | tuned on | held out | file recommends | report: method, ran | report [deg] | "
            "fuse [deg] | file as is [deg] | best default [deg] | data-driven start [deg] | start, rule [deg] | "
            "report / default | report / fuse |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        lines.append(
            f"| {r['family']} | {r['rig']} | {r['tuned_on']} | {r['held_out']} | {r['file_recommends']} | "
            f"{r['report_method']}, {r['ran'].replace('_', ' ')} | {_f(r['report_deg'])} | {_f(r['fuse_deg'])} | "
            f"{_f(r['as_is_deg'])} | {r['default_method']} {_f(r['default_deg'])} | {_f(r['start_deg'])} | "
            f"{_f(r['start_rule_deg'])} | {_f(r['report_deg'] / r['default_deg'], 2)} | "
            f"{_f(r['report_deg'] / r['fuse_deg'], 4)} |")
    s = summary(rows)
    out = [f"Cases: {len(rows)} held-out logs. {load}".strip(), "", *lines, "",
           f"- report <= 1.0 x best untuned default: {s['report_le_default']} of {len(rows)} "
           f"(worst ratio {_f(s['worst_report_over_default'], 3)})",
           f"- report <= 1.05 x fuse: {s['report_le_fuse']} of {len(rows)} "
           f"(max |report / fuse - 1| = {s['max_report_fuse_dev']:.2g})",
           f"- median gain of tuning over the untuned defaults (best default / report): "
           f"{_f(s['median_gain_report'], 3)}x; the tuned file as is (best default / as is): "
           f"{_f(s['median_gain_as_is'], 3)}x; the file as is beat the best default on {s['as_is_wins']} of {len(rows)}",
           f"- which values ran for report's recommended method: {s['ran']}",
           f"- data-driven start worse than the same method's defaults on the held-out log: {s['start_worse']} of "
           f"{s['start_n']}"]
    return "\n".join(out) + "\n"


def summary(rows: list[dict]) -> dict:
    ratio = [r["report_deg"] / r["default_deg"] for r in rows]
    ran: dict = {}
    for r in rows:
        ran[r["ran"]] = ran.get(r["ran"], 0) + 1
    starts = [r for r in rows if math.isfinite(r["start_deg"]) and math.isfinite(r["start_rule_deg"])]
    return {"report_le_default": sum(x <= 1.0 + 1e-12 for x in ratio),
            "worst_report_over_default": max(ratio) if ratio else math.nan,
            "report_le_fuse": sum(r["report_deg"] <= 1.05 * r["fuse_deg"] for r in rows),
            "max_report_fuse_dev": max((abs(r["report_deg"] / r["fuse_deg"] - 1) for r in rows), default=math.nan),
            "median_gain_report": statistics.median(r["default_deg"] / r["report_deg"] for r in rows) if rows else math.nan,
            "median_gain_as_is": statistics.median(r["default_deg"] / r["as_is_deg"] for r in rows) if rows else math.nan,
            "as_is_wins": sum(r["as_is_deg"] < r["default_deg"] for r in rows),
            "ran": ", ".join(f"{k} {v}" for k, v in sorted(ran.items())),
            "start_worse": sum(r["start_deg"] > r["start_rule_deg"] for r in starts), "start_n": len(starts)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path)
    ap.add_argument("--md", type=Path)
    ap.add_argument("--only", default="")
    ap.add_argument("--duration-s", type=float, default=40.0)
    ap.add_argument("--from-json", type=Path)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows = json.loads(a.from_json.read_text()) if a.from_json else run_study(a.duration_s, a.only)
    import os

    load = f"Run time {time.perf_counter() - t0:.0f} s, load average {os.getloadavg()[0]:.1f} (2 cores)." \
        if not a.from_json else ""
    text = render(rows, load)
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))
    if a.md:
        a.md.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
