"""``tiltlog check`` end to end: load each log of ``expected.json``, analyse it, compare, or ``--update``.

Command-level orchestration (like :mod:`tiltlog.cli`, it touches files and filters at once); the
comparison itself is :mod:`tiltlog.expected`.

Each log is read with the channel options its entry records (``channels``: ``--map``, ``--unit``,
``--rate``, ``--time-source``, ``--decimal``); options given on the command line must agree with them unless
``--update`` records them. ``--update`` refuses (and writes nothing) when a log's channels fail the
sanity checks of :func:`channel_problems`: a gate recorded on the wrong channel would pass forever.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from tiltlog.analysis import FUSED_METHODS, LogAnalysis, analyse
from tiltlog.defaults import DEFAULT_SKIP_S
from tiltlog.distribute import run_calls
from tiltlog.errors import ParamsError, TiltlogError
from tiltlog.filters import METHODS
from tiltlog.io import load_log, sanity
from tiltlog.io.outputs import Output, check_outputs
from tiltlog.io.params_file import read_params
from tiltlog.io.spec import parse_spec
from tiltlog.paramset import ParamSet
from tiltlog.expected import (
    DEFAULT_TOLERANCE,
    FORMAT,
    channel_entry,
    compare,
    expected_entry,
    identified_entry,
    read_expected,
    resolve,
)
from tiltlog.render.write import write_json

__all__ = ["CheckOutcome", "FreshLog", "run_check", "check_command", "fresh_metrics", "channel_problems", "HUGE_ERROR_FRACTION"]

#: ``--update`` refuses a log whose best fused method's RMS error exceeds this fraction of the
#: encoder's own standard deviation (and 2 deg): the estimate does not follow the encoder at all.
HUGE_ERROR_FRACTION = 0.5


@dataclass(frozen=True)
class CheckOutcome:
    """What ``check`` prints, and whether it passed."""

    ok: bool
    lines: tuple[str, ...]


@dataclass(frozen=True)
class FreshLog:
    """One log analysed as its entry says: metrics, identification, channel problems."""

    metrics: Mapping[str, Mapping[str, float | None]]
    identified: Mapping[str, float | str | None] | None
    problems: tuple[str, ...]


def channel_problems(analysis: LogAnalysis) -> tuple[str, ...]:
    """Why the channels of an analysed log cannot be trusted as a gate (empty: they can).

    A mapped channel that carries no signal (:func:`tiltlog.io.sanity.channel_problems`; such a log
    is refused before its analysis, see :func:`fresh_metrics`); a gyro whose sign / unit / scale check fails against the encoder;
    no identification (the tilt does not follow the encoder); or a best fused method whose RMS error
    is larger than half of the encoder's own spread (an estimate that does not follow it: the
    wrong joint, say).
    """
    log = analysis.log
    out = list(sanity.channel_problems(log).values())  # one place decides what carries no signal
    if analysis.gyro_check is not None:
        out.extend(f.text for f in analysis.gyro_check.unit_problems)
    if analysis.identified is None and analysis.identify_error:
        out.append(f"not identified: {analysis.identify_error}")
    fused = [analysis.results[m].errors.rms_deg for m in FUSED_METHODS
             if m in analysis.results and analysis.results[m].errors is not None]
    if fused and log.encoder_deg is not None:
        spread = float(np.nanstd(log.encoder_deg))
        best = min(fused)
        if not math.isfinite(best) or best > max(2.0, HUGE_ERROR_FRACTION * spread):
            out.append(f"the best fused method is off by {best:.3g} deg RMS where the encoder spans "
                       f"{spread:.3g} deg (std): the channels do not describe one rig")
    return tuple(dict.fromkeys(out))


def _load(log_path: Path, channels: Mapping):
    spec = parse_spec([f"{k}={v}" for k, v in channels.get("map", {}).items()],
                      [f"{k}={v}" for k, v in channels.get("unit", {}).items()], channels.get("decimal"),
                      channels.get("skip_rows"))
    log = load_log(log_path, spec, rate_hz=channels.get("rate_hz"), time_source=channels.get("time_source"))
    return sanity.require_usable(log)  # a gate on a channel that carries no signal would pass forever


def fresh_metrics(log_path: Path, entry: dict, base: Path, methods: Sequence[str]) -> FreshLog:
    """Analyse one log as its ``expected.json`` entry says (params, skip, channel options)."""
    paramset = None
    if entry.get("params"):
        ppath = resolve(base, entry["params"])
        paramset = ParamSet.from_tables(read_params(ppath), source=str(ppath))
    log = _load(log_path, entry.get("channels") or {})
    if not log.has_encoder:
        raise ParamsError(f"{log_path}: check needs an encoder to measure errors against")
    analysis = analyse(log, paramset=paramset, methods=methods, skip_s=float(entry.get("skip_s", DEFAULT_SKIP_S)))
    metrics = {m: {"rms_deg": r.errors.rms_deg, "max_deg": r.errors.max_deg} for m, r in analysis.results.items()}
    from_params = paramset is not None and paramset.identified is not None
    identified = None if from_params else identified_entry(analysis.identified)
    return FreshLog(metrics, identified, channel_problems(analysis))


def _fresh_or_error(log_path: Path, entry: dict, base: Path, methods: Sequence[str]) -> FreshLog | TiltlogError:
    """:func:`fresh_metrics`, its :class:`TiltlogError` returned rather than raised (so that a worker hands it back
    with the log it belongs to)."""
    try:
        return fresh_metrics(log_path, entry, base, methods)
    except TiltlogError as exc:
        return exc


def _key_for(path: str, base: Path) -> str:
    p = Path(path).resolve()
    try:
        return os.path.relpath(p, base.resolve())
    except ValueError:  # another drive (Windows)
        return str(p)


def _describe(ch: Mapping) -> str:
    parts = [f"--map {k}={v}" for k, v in ch.get("map", {}).items()]
    parts += [f"--unit {k}={v}" for k, v in ch.get("unit", {}).items()]
    if ch.get("rate_hz") is not None:
        parts.append(f"--rate {ch['rate_hz']:g}")
    if ch.get("time_source"):
        parts.append(f"--time-source {ch['time_source']}")
    if ch.get("decimal"):
        parts.append(f"--decimal {ch['decimal']}")
    return " ".join(parts) or "the defaults"


def run_check(
    expected_path: str | os.PathLike,
    log_paths: Sequence[str] = (),
    *,
    update: bool = False,
    channels: Mapping | None = None,
    progress: Callable[[str], None] | None = None,
    jobs: int = 1,
    scheduler: str | None = None,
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
        Rewrite the file with the fresh metrics (new logs are added with all methods). Refused, with
        nothing written, when any log's channels fail :func:`channel_problems`.
    channels : Mapping, optional
        Channel options from the command line (``{"map": [...], "unit": [...], "rate_hz", "time_source",
        "decimal"}``,
        raw items) for the logs of ``log_paths``; without ``update`` they must equal the recorded ones.

    Raises
    ------
    ParamsError
        No logs, logs missing from the file, options that differ from the recorded ones, or an
        ``--update`` refused.
    """
    given = None
    if channels is not None and (channels.get("map") or channels.get("unit") or channels.get("rate_hz") is not None
                                 or channels.get("time_source") or channels.get("decimal")):
        # malformed items fail here, before any work
        parse_spec(channels.get("map", ()), channels.get("unit", ()), channels.get("decimal"))
        given = channel_entry(channels.get("map", ()), channels.get("unit", ()), channels.get("rate_hz"),
                              channels.get("time_source"), channels.get("decimal"))
        if not log_paths:
            raise ParamsError("channel options (--map, --unit, --rate, --time-source, --decimal) need the LOG(s) "
                              "they apply to")
    base = Path(expected_path).resolve().parent
    if update and not Path(expected_path).exists():
        expected = {"format": FORMAT, "tolerance": dict(DEFAULT_TOLERANCE), "logs": {}}
    else:
        expected = read_expected(expected_path)
    keys = [_key_for(p, base) for p in log_paths] if log_paths else list(expected["logs"])
    if not keys:
        raise ParamsError(f"{expected_path}: no logs to check (give LOG paths, with --update to add them)")
    missing = [k for k in keys if k not in expected["logs"]]
    if missing and not update:
        raise ParamsError(f"{expected_path} has no expectations for {missing}; add them with --update")
    entries = {}
    for key in keys:
        entry = dict(expected["logs"].get(key) or {"skip_s": DEFAULT_SKIP_S, "params": None,
                                                   "methods": {m: {} for m in METHODS}})
        recorded = entry.get("channels") or channel_entry()
        if given is not None and given != recorded:
            if not update:
                raise ParamsError(f"{key}: the channel options given ({_describe(given)}) differ from the recorded "
                                  f"ones ({_describe(recorded)}); record them with --update")
            recorded = given
        entry["channels"] = recorded
        entries[key] = entry
    if update:  # the expected file is this command's output: never over a log or a params file
        params = [str(resolve(base, e["params"])) for e in entries.values() if e.get("params")]
        check_outputs([str(resolve(base, k)) for k in keys] + params, [Output(str(expected_path), "--expected")])

    calls = []
    for key in keys:
        entry = entries[key]
        methods = [m for m in METHODS if m in entry["methods"]] or list(METHODS)
        calls.append((resolve(base, key), entry, base, methods if "tilt" in methods else ["tilt", "gyro", *methods]))
    fresh: dict[str, FreshLog] = {}
    for n, done in enumerate(run_calls(_fresh_or_error, calls, jobs=jobs, scheduler=scheduler,
                                       say=progress or (lambda _m: None)), 1):
        key = keys[done.index]
        if done.died is not None:
            raise TiltlogError(f"{key}: not checked: {done.died}")
        if isinstance(done.value, TiltlogError):
            msg = str(done.value)
            raise type(done.value)(msg if key in msg or str(resolve(base, key)) in msg else f"{key}: {msg}") from None
        fresh[key] = done.value
        if progress:
            progress(f"[{n}/{len(keys)}] checked {key}")
    fresh = {k: fresh[k] for k in keys}  # the order of the file, however they finished

    if update:
        bad = {k: f.problems for k, f in fresh.items() if f.problems}
        if bad:
            raise ParamsError("not recording " + "; ".join(f"{k}: " + ", ".join(p) for k, p in bad.items())
                              + " (fix the channel options; nothing was written)")
        for key in keys:
            entry = entries[key]
            methods = expected["logs"].get(key, {}).get("methods") or fresh[key].metrics
            chosen = {m: fresh[key].metrics[m] for m in methods if m in fresh[key].metrics}
            expected["logs"][key] = expected_entry(chosen, float(entry.get("skip_s", DEFAULT_SKIP_S)), entry.get("params"),
                                                   channels=entry["channels"], identified=fresh[key].identified)
        expected["format"] = FORMAT
        expected = {"format": FORMAT, **{k: v for k, v in expected.items() if k != "format"}}
        write_json(expected, expected_path)
        return CheckOutcome(True, (f"updated {expected_path}: {len(keys)} log(s)",))

    sub = {"tolerance": expected.get("tolerance"), "logs": {k: expected["logs"][k] for k in keys}}
    result = compare(sub, {k: f.metrics for k, f in fresh.items()}, {k: f.identified for k, f in fresh.items()})
    lines = [f"REGRESSION {f.describe()}" for f in result.regressions]
    lines += [f"improved   {f.describe()} (record it with --update)" for f in result.improvements]
    lines += [f"warning    {k}: {p}" for k, f in fresh.items() for p in f.problems]
    n_bad = len(result.regressions)
    ungated = [k for k in keys if not isinstance(expected["logs"][k].get("identified"), dict)]
    lines.append(
        f"check: {len(result.findings)} metrics on {len(keys)} log(s): "
        + ("all within tolerance" if n_bad == 0 else f"{n_bad} got worse beyond tolerance")
        + (f"; identification not gated for {len(ungated)} log(s) (none recorded: add with --update)"
           if ungated else "")
    )
    return CheckOutcome(result.ok, tuple(lines))


def check_command(expected_path: str, log_paths: Sequence[str] = (), *, update: bool = False,
                  channels: Mapping | None = None, jobs: int = 1, scheduler: str | None = None) -> None:
    """What the CLI calls: :func:`run_check`, its lines on stdout, exit status 1 on a regression."""
    import click

    from tiltlog.commands.session import progress

    outcome = run_check(expected_path, log_paths, update=update, channels=channels, progress=progress, jobs=jobs,
                        scheduler=scheduler)
    for line in outcome.lines:
        click.echo(line)
    if not outcome.ok:
        raise SystemExit(1)
