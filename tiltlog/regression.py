"""``tiltlog check`` end to end: load each log of ``expected.json``, analyse it, compare, or ``--update``.

Command-level orchestration (like :mod:`tiltlog.cli`, it touches files and filters at once); the
comparison itself is :mod:`tiltlog.report.check`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from tiltlog.analysis import analyse
from tiltlog.errors import ParamsError
from tiltlog.filters import METHODS
from tiltlog.io import load_log
from tiltlog.io.params import read_params
from tiltlog.paramset import ParamSet
from tiltlog.report.check import DEFAULT_TOLERANCE, compare, expected_entry, read_expected, resolve
from tiltlog.report.write import write_json

__all__ = ["CheckOutcome", "run_check", "fresh_metrics"]


@dataclass(frozen=True)
class CheckOutcome:
    """What ``check`` prints, and whether it passed."""

    ok: bool
    lines: tuple[str, ...]


def fresh_metrics(log_path: Path, entry: dict, base: Path, methods: Sequence[str]) -> dict:
    """Analyse one log as its ``expected.json`` entry says; ``{method: {"rms_deg", "max_deg"}}``."""
    paramset = None
    if entry.get("params"):
        ppath = resolve(base, entry["params"])
        paramset = ParamSet.from_tables(read_params(ppath), source=str(ppath))
    log = load_log(log_path)
    if not log.has_encoder:
        raise ParamsError(f"{log_path}: check needs an encoder to measure errors against")
    analysis = analyse(log, paramset=paramset, methods=methods, skip_s=float(entry.get("skip_s", 2.0)))
    return {m: {"rms_deg": r.errors.rms_deg, "max_deg": r.errors.max_deg} for m, r in analysis.results.items()}


def _key_for(path: str, base: Path) -> str:
    p = Path(path).resolve()
    try:
        return os.path.relpath(p, base.resolve())
    except ValueError:  # another drive (Windows)
        return str(p)


def run_check(
    expected_path: str | os.PathLike,
    log_paths: Sequence[str] = (),
    *,
    update: bool = False,
    progress: Callable[[str], None] | None = None,
) -> CheckOutcome:
    """Re-run the analysis of ``log_paths`` (default: every log in the file) and compare or update.

    Parameters
    ----------
    expected_path : path
        The golden metrics file.
    log_paths : sequence of str
        Logs to check (paths as given on the command line); they must be in the file unless
        ``update``.
    update : bool
        Rewrite the file with the fresh metrics (new logs are added with all methods).
    """
    base = Path(expected_path).resolve().parent
    if update and not Path(expected_path).exists():
        expected = {"tolerance": dict(DEFAULT_TOLERANCE), "logs": {}}
    else:
        expected = read_expected(expected_path)
    keys = [_key_for(p, base) for p in log_paths] if log_paths else list(expected["logs"])
    if not keys:
        raise ParamsError(f"{expected_path}: no logs to check (give LOG paths, with --update to add them)")
    missing = [k for k in keys if k not in expected["logs"]]
    if missing and not update:
        raise ParamsError(f"{expected_path} has no expectations for {missing}; add them with --update")

    fresh = {}
    for i, key in enumerate(keys, 1):
        entry = expected["logs"].get(key, {"skip_s": 2.0, "params": None, "methods": {m: {} for m in METHODS}})
        methods = [m for m in METHODS if m in entry["methods"]] or list(METHODS)
        if progress:
            progress(f"[{i}/{len(keys)}] checking {key}")
        fresh[key] = fresh_metrics(resolve(base, key), entry, base, ["tilt", "gyro", *methods] if "tilt" not in methods else methods)

    if update:
        for key in keys:
            entry = expected["logs"].get(key, {"skip_s": 2.0, "params": None})
            methods = expected["logs"].get(key, {}).get("methods") or fresh[key]
            chosen = {m: fresh[key][m] for m in methods if m in fresh[key]}
            expected["logs"][key] = expected_entry(chosen, float(entry.get("skip_s", 2.0)), entry.get("params"))
        write_json(expected, expected_path)
        return CheckOutcome(True, (f"updated {expected_path}: {len(keys)} log(s)",))

    sub = {"tolerance": expected.get("tolerance"), "logs": {k: expected["logs"][k] for k in keys}}
    result = compare(sub, fresh)
    lines = [f"REGRESSION {f.describe()}" for f in result.regressions]
    lines += [f"improved   {f.describe()} (record it with --update)" for f in result.improvements]
    n_bad = len(result.regressions)
    lines.append(
        f"check: {len(result.findings)} metrics on {len(keys)} log(s): "
        + ("all within tolerance" if n_bad == 0 else f"{n_bad} got worse beyond tolerance")
    )
    return CheckOutcome(result.ok, tuple(lines))
