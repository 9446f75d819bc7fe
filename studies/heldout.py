"""Held-out study (issue 10 item 7): tune on one motion, judge on the others, on two rig families and BROAD.

    python studies/heldout.py [--quick] [--multi] [--logs-dir DIR] [--json FILE] [--only TEXT] [--no-broad]
    python studies/heldout.py --from-json A.json [B.json ...]

Two rig families: ``tiltlog simulate``'s (:class:`tiltlog.simulate.RigConfig`, motions one-direction,
swing, fast) and the independent rig of ``studies/indep_rig.py`` (its own physics: centripetal
acceleration, a discrete internal filter at its own clock, accelerometer noise through atan2, a
gyro scale error, a +-90 deg pitch; motions one-direction, swing, fast, mixed). Every log is
written as CSV and read back with :func:`tiltlog.io.load_log`. For each rig, a log of one motion is
identified and tuned (the full run tunes on every motion in turn; ``--quick`` on one motion per rig,
rotating, and shorter logs), and the tuned parameters file is replayed, as ``report --params``
does, on the logs of each *other* motion. Per held-out log:

* ``rec``: the recommended method with the tuned file (identification of the tuning log);
* ``paper``: the paper's pipeline with default parameters, the held-out log identified itself
  (what ``tiltlog report`` on that log alone runs);
* ``model0``: ``model`` identified on the held-out log with the data-driven starting values
  (:func:`tiltlog.tune.starting_params`) -- no tuning;
* ``tilt``, ``gyro``: the raw tilt and the integrated gyro.

Targets: ``rec <= 0.5 paper`` and ``rec <= 1.05 model0`` on every held-out log. BROAD
(``/work/shared/data/broad``): each log tuned in turn, the other five held out; target ``rec <= 0.5
min(tilt, gyro)``. Identification accuracy on the independent rig: pure delay, group delay and
bandwidth against the numerically computed truth, and the family chosen.

BROAD tuned on several logs together: leave-one-log-out (tune on five, hold out the sixth) and
slow <-> fast trials. All the tiltlog calls that tune and replay are in :func:`tune_and_replay`
(the merged ``tune``: one or several logs, ``validate``); the baselines are in :func:`baselines`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence


sys.path.insert(0, str(Path(__file__).resolve().parent))
import indep_rig  # noqa: E402  (a sibling module of the study, not part of the package)

from tiltlog.analysis import run_one  # noqa: E402
from tiltlog.errors import TiltlogError  # noqa: E402
from tiltlog.filters import run_method  # noqa: E402
from tiltlog.io import load_log  # noqa: E402
from tiltlog.log import Log  # noqa: E402
from tiltlog.metrics import DEFAULT_SKIP_S, error_metrics, evaluation_window  # noqa: E402
from tiltlog.paramset import Identified, ParamSet  # noqa: E402
from tiltlog.resolve import log_evidence, resolve_filter  # noqa: E402
from tiltlog.sensor_choice import choose_sensor  # noqa: E402
from tiltlog.sysid.identify import identify  # noqa: E402
from tiltlog.tune import identify_for_tuning, method_start, starting_params, tune  # noqa: E402
from heldout_tables import render  # noqa: E402

BROAD_DIR = Path("/work/shared/data/broad")
SIM_MOTIONS = ("one-direction", "swing", "fast")
_HZ200 = dict(gyro_rate_hz=200.0, encoder_rate_hz=200.0, truth_rate_hz=200.0)
#: tiltlog simulate's rigs (RigConfig fields), a spread of filters, delays, rates, noise and a clipping gyro.
SIM_RIGS = {
    "S1 default (MA 0.6 s, 0.2 s, 100 Hz)": {},
    "S2 1st order 0.16 Hz, 0.1 s": dict(tilt_filter="first_order", tilt_bandwidth_hz=0.16, tilt_delay_s=0.1),
    "S3 2nd order 0.3 Hz, 0.3 s, 200 Hz": dict(tilt_filter="second_order", tilt_bandwidth_hz=0.3, tilt_delay_s=0.3,
                                               **_HZ200),
    "S4 1st order 0.5 Hz, 0.4 s, noisy": dict(tilt_filter="first_order", tilt_bandwidth_hz=0.5, tilt_delay_s=0.4,
                                              tilt_noise_deg=0.3, gyro_noise_dps=0.4),
    "S5 MA 0.3 s, 0.05 s, tilt 50 Hz, gyro +-40, 200 Hz": dict(tilt_window_s=0.3, tilt_delay_s=0.05,
                                                             tilt_rate_hz=50.0, gyro_range_dps=40.0, **_HZ200),
}


# --------------------------------------------------------------------------------------------- glue
#: The method-table keys the rule before issue 21 re-based with the log's own model (kept here for its variants).
MODEL_COUPLED_KEYS = ("A1_deg2", "q_angle_deg2_per_s", "q_bias_dps2_per_s", "beta_rad_s", "delay_s", "gyro_lag_s",
                      "gyro_scale")


def resolve_params(method, log, identified, paramset=None):
    """The one resolution (tiltlog.resolve) of ``identified`` + ``paramset``'s table on ``log``, as it is."""
    from dataclasses import replace

    ps = replace(paramset, identified=identified) if paramset is not None else ParamSet(identified=identified)
    return resolve_filter(method, log_evidence(log, ps, identify=False), ps, choose=False).params


def _rebased(paramset: ParamSet, log: Log, identified: Identified) -> ParamSet:
    """The rule before issue 21: the file's model-coupled keys replaced by ``log``'s own data-driven start."""
    from dataclasses import replace

    start = starting_params(log, identified)
    methods = {}
    for name, table in paramset.methods.items():
        own = method_start(start, name, log, identified)
        methods[name] = {k: (float(own[k]) if k in MODEL_COUPLED_KEYS and k in own else v) for k, v in table.items()}
    return replace(paramset, methods=methods)


@dataclass(frozen=True)
class Replay:
    """A tuned parameters file replayed on held-out logs (``error`` set when tuning was refused)."""

    recommended: str
    held_out_rms_deg: tuple[float, ...]
    tuned_rms_deg: float = math.nan
    error: str = ""
    sensor_used: tuple[str, ...] = ()  # per held-out log: file / log (tiltlog.sensor_choice)
    variants: tuple[dict, ...] = ()    # per held-out log: rec RMS under other rules (see tune_and_replay)


def tune_and_replay(tune_logs: Sequence[Log], held: Sequence[Log], skip_s: float = DEFAULT_SKIP_S,
                    validate: Sequence[Log] = (), held_identifications: Sequence | None = None) -> Replay:
    """Identify and tune on ``tune_logs`` as ``tiltlog tune A [B ...] [--validate V ...] -o p.toml`` does,
    replay ``p.toml`` on each of ``held`` as ``tiltlog report --params p.toml`` does.

    One identification for all tuning logs (:func:`tiltlog.tune.identify_for_tuning`), the merged
    :func:`tiltlog.tune.tune` (held out on time blocks with one log, leave-one-log-out with
    several, ``validate`` logs held out for the recommendation), the params file written as text
    and read back (:meth:`ParamSet.to_tables` / :meth:`ParamSet.from_tables`: rate-free, what a
    file carries), and per held-out log :func:`run_one` with the file's ``[identified]`` and
    tables, :func:`resolve_params` taking what that log shows afresh (rate, clipping, bias) -- and,
    as ``report --params`` does on a log with an encoder, the sensor model chosen by
    :func:`tiltlog.sensor_choice.choose_sensor` (the file's or the held-out log's own identification;
    ``held_identifications``: the held-out logs identified already, None where refused).
    """
    try:
        identified = identify_for_tuning(list(tune_logs))
        result = tune(list(tune_logs), identified, validate=list(validate), skip_s=skip_s)
    except TiltlogError as exc:
        return Replay("", tuple(math.nan for _ in held), error=f"{type(exc).__name__}: {exc}")
    ps = ParamSet.from_tables(result.paramset().to_tables(), source="tuned")
    rec = ps.recommended
    out, used, variants = [], [], []
    idents = list(held_identifications) if held_identifications is not None else [None] * len(held)
    for h, ident in zip(held, idents):
        err = None
        if held_identifications is None:
            try:
                ident = identify(h)
            except TiltlogError as exc:
                err = str(exc)
        choice = choose_sensor(h, ps, ident, err)
        window = evaluation_window(h.n_samples, h.sample_rate_hz, skip_s)

        def rms(identified, paramset):
            return float(run_one(rec, h, identified, paramset, window=window, with_bandwidth=False).errors.rms_deg)

        # the rule: the one resolution (tiltlog.resolve: tuned file / tuned on the log's model / CLI defaults)
        from dataclasses import replace as _replace

        ev = _replace(log_evidence(h, ps, identify=False, skip_s=skip_s), identification=ident, identify_error=err,
                      sensor_choice=choice)
        resolved = resolve_filter(rec, ev, ps)
        rule = float(error_metrics(resolved.estimate.theta_deg, h.encoder_deg, window).rms_deg) \
            if resolved.estimate is not None else rms(resolved.identified, ps)
        out.append(rule)
        used.append(choice.used)
        # the same replay under other rules (each equal to the rule's own where the rule made it): the file as
        # is; the chosen model with the file's tuned values; the chosen model with the log's own starting
        # values (the rule for `log`); the log's own model and starting values whatever the choice
        by_file = choice.used == "file"
        v = {"file_as_is": rms(ps.identified, ps),
             "chosen_file_noise": rms(choice.identified, ps), "ran": resolved.ran,
             "file_sse_deg2": choice.file_held_out_sse_deg2, "log_sse_deg2": choice.log_held_out_sse_deg2}
        if ident is not None:
            own = ident.summary()
            v["chosen_log_noise"] = rms(choice.identified, _rebased(ps, h, choice.identified))
            v["log_own"] = rms(own, _rebased(ps, h, own))
            # upper edges of the excited bands, the file's and this log's: a tie rule by band was tried on them
            v["band_top_hz"] = [(i.figures.get("excited_band_hz") or [None, None])[1] for i in (ps.identified, own)]
            v["intervals"] = [i.figures.get("intervals") for i in (ps.identified, own)]
            v["models"] = [i.sensor.to_dict() for i in (ps.identified, own)]
        variants.append(v)
    return Replay(rec, tuple(out), float(result.methods[rec].rms_tuned_deg), sensor_used=tuple(used),
                  variants=tuple(variants))


@dataclass(frozen=True)
class Baselines:
    """Untuned figures on one log, the log identified by itself."""

    paper_deg: float
    model0_deg: float
    tilt_deg: float
    gyro_deg: float
    identification: object | None  # tiltlog.sysid.identify.Identification
    identify_error: str = ""


def baselines(log: Log, skip_s: float = DEFAULT_SKIP_S) -> Baselines:
    """``paper`` with default parameters, ``model`` with the starting values, raw tilt, integrated gyro."""
    window = evaluation_window(log.n_samples, log.sample_rate_hz, skip_s)
    ident, identified, err = None, None, ""
    try:
        ident = identify(log)
        identified = Identified.from_identification(ident)
    except TiltlogError as exc:
        err = f"{type(exc).__name__}: {exc}"

    def rms(method):
        return float(run_one(method, log, identified, None, window=window, with_bandwidth=False).errors.rms_deg)

    model0 = math.nan
    if identified is not None:
        # tune's own start for model (gyro lag, scale and rail included), resolved as a params file is
        st = method_start(starting_params(log, identified), "model", log, identified)
        p = resolve_params("model", log, identified, ParamSet(methods={"model": st}))
        model0 = float(error_metrics(run_method("model", log, p, identified.sensor).theta_deg, log.encoder_deg,
                                     window).rms_deg)
    return Baselines(rms("paper"), model0, rms("tilt"), rms("gyro"), ident, err)


# --------------------------------------------------------------------------------------------- logs
def _sim_log(name: str, opts: dict, motion: str, seed: int, duration_s: float, logs_dir: Path) -> Path:
    from tiltlog.simulate import RigConfig, simulate

    path = logs_dir / f"sim_{name.split()[0]}_{motion}.csv"
    simulate(RigConfig(profile=motion, duration_s=duration_s, seed=seed, **opts)).write(path, "csv")
    return path


def _indep_log(rig: indep_rig.IndepRig, motion: str, seed: int, duration_s: float, logs_dir: Path) -> Path:
    path = logs_dir / f"indep_{rig.name.split()[0]}_{motion}.csv"
    indep_rig.write_csv(path, indep_rig.record(rig, motion, duration_s, seed))
    return path


def rig_logs(duration_s: float, logs_dir: Path, only: str = ""):
    """Yield ``(index, family, rig name, {motion: Path}, true sensor or None)`` for every rig, writing its logs.

    ``index`` counts every rig of both families, also those ``only`` leaves out (``--quick`` rotates
    the tuning motion by it, so a rig is tuned on the same motion with or without ``--only``).
    """
    for i, (name, opts) in enumerate(SIM_RIGS.items()):
        if only in name:
            yield i, "simulate", name, {m: _sim_log(name, opts, m, 100 * i + k + 1, duration_s, logs_dir)
                                        for k, m in enumerate(SIM_MOTIONS)}, None
    for i, rig in enumerate(indep_rig.RIGS):
        if only in rig.name:
            yield len(SIM_RIGS) + i, "indep", rig.name, {m: _indep_log(rig, m, 1000 + 100 * i + k, duration_s, logs_dir)
                                                         for k, m in enumerate(indep_rig.MOTIONS)}, indep_rig.true_sensor(rig)


def _load(path: Path) -> Log:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_log(path)


# --------------------------------------------------------------------------------------------- study
def rig_study(duration_s: float, logs_dir: Path, quick: bool, only: str = "",
              multi: bool = False, checkpoint=None) -> tuple[list[dict], list[dict]]:
    """Held-out rows and identification rows for both rig families.

    ``multi``: also tune on every motion but one together (``tiltlog tune A B [C]``) and hold out
    that one (rows with ``tuned_on`` joined by ``+``, ``family`` suffixed `` several``).
    """
    rows, ident_rows = [], []
    for r_i, family, name, paths, truth in rig_logs(duration_s, logs_dir, only):
        logs = {m: _load(p) for m, p in paths.items()}
        base = {m: baselines(lg) for m, lg in logs.items()}
        if truth is not None:
            ident_rows += [_ident_row(name, m, logs[m], base[m], truth) for m in logs]
        motions = list(logs)
        tune_motions = [motions[r_i % len(motions)]] if quick else motions
        for tm in tune_motions:
            held_m = [m for m in motions if m != tm]
            rep = tune_and_replay([logs[tm]], [logs[m] for m in held_m],
                                  held_identifications=[base[m].identification for m in held_m])
            for j, (m, rec_rms) in enumerate(zip(held_m, rep.held_out_rms_deg)):
                b = base[m]
                rows.append({"family": family, "rig": name, "tuned_on": tm, "held_out": m,
                             "recommended": rep.recommended, "error": rep.error, "rec_deg": rec_rms,
                             "sensor_used": rep.sensor_used[j] if rep.sensor_used else "",
                             "variants": rep.variants[j] if rep.variants else {},
                             "paper_deg": b.paper_deg, "model0_deg": b.model0_deg, "tilt_deg": b.tilt_deg,
                             "gyro_deg": b.gyro_deg, "tuned_rms_deg": rep.tuned_rms_deg})
            print(f"  {name} tuned on {tm}: {rep.recommended or rep.error}", file=sys.stderr)
        for hm in (motions if multi else []):
            tms = [m for m in motions if m != hm]
            rep = tune_and_replay([logs[m] for m in tms], [logs[hm]], held_identifications=[base[hm].identification])
            b = base[hm]
            rows.append({"family": family + " several", "rig": name, "tuned_on": "+".join(tms), "held_out": hm,
                         "recommended": rep.recommended, "error": rep.error, "rec_deg": rep.held_out_rms_deg[0],
                         "sensor_used": rep.sensor_used[0] if rep.sensor_used else "",
                         "variants": rep.variants[0] if rep.variants else {},
                         "paper_deg": b.paper_deg, "model0_deg": b.model0_deg, "tilt_deg": b.tilt_deg,
                         "gyro_deg": b.gyro_deg, "tuned_rms_deg": rep.tuned_rms_deg})
            print(f"  {name} tuned on {'+'.join(tms)}: {rep.recommended or rep.error}", file=sys.stderr)
        if checkpoint is not None:
            checkpoint(rows, ident_rows)
    return rows, ident_rows


def short_ident_study(duration_s: float, logs_dir: Path, only: str = "") -> list[dict]:
    """Identification alone on short logs of the independent rig (every rig and motion, other seeds)."""
    rows = []
    for i, rig in enumerate(indep_rig.RIGS):
        if only not in rig.name:
            continue
        for k, m in enumerate(indep_rig.MOTIONS):
            path = logs_dir / f"short_{rig.name.split()[0]}_{m}.csv"
            indep_rig.write_csv(path, indep_rig.record(rig, m, duration_s, 5000 + 100 * i + k))
            log = _load(path)
            try:
                b = Baselines(math.nan, math.nan, math.nan, math.nan, identify(log))
            except TiltlogError as exc:
                b = Baselines(math.nan, math.nan, math.nan, math.nan, None, f"{type(exc).__name__}: {exc}")
            rows.append(_ident_row(rig.name, m, log, b, indep_rig.true_sensor(rig)))
    return rows


def _ident_row(rig: str, motion: str, log: Log, b: Baselines, truth: indep_rig.TrueSensor) -> dict:
    row = {"rig": rig, "motion": motion, "duration_s": log.duration_s, "rate_hz": log.sample_rate_hz,
           "true_kind": truth.kind,
           "true_pure_delay_s": truth.pure_delay_s, "true_group_delay_s": truth.group_delay_s,
           "true_bandwidth_hz": truth.bandwidth_hz, "error": b.identify_error}
    if b.identification is not None:
        m = b.identification.model
        row.update(kind=m.kind, pure_delay_s=float(m.delay_s), group_delay_s=float(m.group_delay_s),
                   bandwidth_hz=float(m.bandwidth_hz))
    return row


#: BROAD's slow trials (peak rate up to a few hundred deg/s) and fast ones (900-1450 deg/s, see its README).
BROAD_SLOW = ("broad_01_y", "broad_04_x", "broad_05_x")
BROAD_FAST = ("broad_06_x", "broad_07_x", "broad_09_y")


def _broad_rows(how: str, tuned: Sequence[str], held: Sequence[str], logs: dict, base: dict) -> list[dict]:
    rep = tune_and_replay([logs[k] for k in tuned], [logs[h] for h in held],
                          held_identifications=[base[h].identification for h in held])
    print(f"  BROAD {how} tuned on {'+'.join(tuned)}: {rep.recommended or rep.error}", file=sys.stderr)
    used = rep.sensor_used or ("",) * len(held)
    variants = rep.variants or ({},) * len(held)
    return [{"split": how, "tuned_on": "+".join(tuned), "held_out": h, "recommended": rep.recommended,
             "error": rep.error, "rec_deg": v, "tilt_deg": base[h].tilt_deg, "gyro_deg": base[h].gyro_deg,
             "paper_deg": base[h].paper_deg, "model0_deg": base[h].model0_deg, "sensor_used": u, "variants": x}
            for h, v, u, x in zip(held, rep.held_out_rms_deg, used, variants)]


def broad_study(quick: bool, checkpoint=None, several_only: bool = False) -> tuple[list[dict], list[dict], list[dict]]:
    """BROAD: each log tuned in turn (the others held out); and, tuned on several logs together,
    leave-one-log-out (tune on five, hold out the sixth) and slow <-> fast; each log's own baselines.

    ``quick`` leaves out the several-log splits but one (tune on the slow trials, hold out the fast);
    ``several_only`` the single-log rows.
    """
    paths = sorted(BROAD_DIR.glob("broad_*.csv"))
    if not paths:
        return [], [], []
    logs = {p.stem: _load(p) for p in paths}
    base = {k: baselines(lg) for k, lg in logs.items()}
    per_log = [{"log": k, "duration_s": lg.duration_s, "rate_hz": lg.sample_rate_hz, "tilt_deg": base[k].tilt_deg,
                "gyro_deg": base[k].gyro_deg, "paper_deg": base[k].paper_deg, "model0_deg": base[k].model0_deg,
                "identify_error": base[k].identify_error} for k, lg in logs.items()]
    rows, multi, splits = [], [], []
    if all(k in logs for k in BROAD_SLOW + BROAD_FAST):
        splits = [("slow->fast", BROAD_SLOW, BROAD_FAST)]
        if not quick:
            splits.append(("fast->slow", BROAD_FAST, BROAD_SLOW))
    if not quick:
        splits += [("leave-one-out", [k for k in logs if k != h], [h]) for h in logs]
    # tuned on several logs first (the tool's advice), then each log alone
    for how, tuned, held in splits:
        multi += _broad_rows(how, tuned, held, logs, base)
        if checkpoint is not None:
            checkpoint(rows, per_log, multi)
    for k in ([] if several_only else logs):
        rows += _broad_rows("one", [k], [h for h in logs if h != k], logs, base)
        if checkpoint is not None:
            checkpoint(rows, per_log, multi)
    return rows, per_log, multi


def _save(path: Path, res: dict) -> None:
    from tiltlog.io.atomic import atomic_write

    with atomic_write(path) as fh:
        json.dump(res, fh, indent=1, default=float)


def merge_runs(runs: Sequence[dict]) -> dict:
    """Several saved runs (e.g. ``--only S``, ``--only R`` and BROAD run apart) as one: rows joined in order."""
    if not runs:
        raise ValueError("no run to merge")
    out = dict(runs[0])
    for key in ("rigs", "identification", "short_identification", "broad", "broad_logs", "broad_multi"):
        out[key] = [row for r in runs for row in r.get(key, [])]
    out["elapsed_s"] = sum(float(r.get("elapsed_s", 0.0)) for r in runs)
    out["commit"] = ", ".join(dict.fromkeys(r.get("commit", "") for r in runs if r.get("commit")))
    return out


def _commit() -> str:
    import subprocess

    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=Path(__file__).resolve().parent, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="40 s logs, one tuning motion per rig (rotating)")
    ap.add_argument("--duration", type=float, default=None, help="log length in s (default 60, --quick 40)")
    ap.add_argument("--logs-dir", type=Path, default=None, help="keep the generated CSV logs here")
    ap.add_argument("--json", type=Path, default=None, help="write every row as JSON to this file")
    ap.add_argument("--from-json", type=Path, nargs="+", default=None,
                    help="print the tables of saved --json files (several: their rows joined), compute nothing")
    ap.add_argument("--only", default="", help="only the rigs whose name contains this text")
    ap.add_argument("--multi", action="store_true",
                    help="also tune each rig on all motions but one together and hold out that one")
    ap.add_argument("--no-broad", action="store_true", help="skip the BROAD logs")
    ap.add_argument("--broad-several-only", action="store_true",
                    help="BROAD: only the splits tuned on several logs (leave-one-out, slow <-> fast)")
    ap.add_argument("--no-rigs", action="store_true", help="skip the rig families (BROAD only)")
    ap.add_argument("--short", type=float, default=20.0, help="length of the short identification logs in s")
    args = ap.parse_args(argv)
    if args.from_json:
        try:
            print(render(merge_runs([json.loads(p.read_text()) for p in args.from_json])))
        except (OSError, ValueError, KeyError) as exc:
            ap.error(f"--from-json {' '.join(map(str, args.from_json))}: not a saved run ({exc})")
        return
    duration = args.duration or (40.0 if args.quick else 60.0)
    t0 = time.time()
    with tempfile.TemporaryDirectory(prefix="heldout-") as tmp:
        logs_dir = args.logs_dir or Path(tmp)
        logs_dir.mkdir(parents=True, exist_ok=True)
        def checkpoint(rows, ident_rows):  # the rigs done so far, kept should the run be stopped
            if args.json:
                _save(args.json.with_suffix(".partial.json"),
                      {"duration_s": duration, "short_s": args.short, "quick": args.quick,
                       "elapsed_s": time.time() - t0, "rigs": rows, "identification": ident_rows,
                       "commit": _commit()})

        rows, ident_rows, short_rows = [], [], []
        if not args.no_rigs:
            rows, ident_rows = rig_study(duration, logs_dir, args.quick, args.only, args.multi, checkpoint)
            short_rows = short_ident_study(args.short, logs_dir, args.only)
    def broad_checkpoint(rows, per_log, multi):
        if args.json:
            _save(args.json.with_suffix(".broad.partial.json"),
                  {"duration_s": duration, "short_s": args.short, "quick": args.quick, "elapsed_s": time.time() - t0,
                   "rigs": [], "identification": [], "short_identification": [], "broad": rows,
                   "broad_logs": per_log, "broad_multi": multi, "commit": _commit()})

    broad_rows, broad_logs, broad_multi = ([], [], []) if args.no_broad else broad_study(args.quick, broad_checkpoint,
                                                                                       args.broad_several_only)
    res = {"duration_s": duration, "short_s": args.short, "quick": args.quick, "elapsed_s": time.time() - t0,
           "rigs": rows, "identification": ident_rows, "short_identification": short_rows,
           "broad": broad_rows, "broad_logs": broad_logs,
           "broad_multi": broad_multi, "commit": _commit()}
    if args.json:  # first, so that the run is kept even if printing fails
        _save(args.json, res)
    print(render(res))


if __name__ == "__main__":
    main()
