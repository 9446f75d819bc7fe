"""``tiltlog check``: compare fresh metrics of sample logs with golden ones (a CI regression gate).

``expected.json``::

    {
      "tolerance": {"rel": 0.05, "abs_deg": 0.02},
      "logs": {
        "swing.csv": {"skip_s": 2.0, "params": null,
                      "methods": {"paper": {"rms_deg": 1.23, "max_deg": 4.56}, ...}},
        ...
      }
    }

Log paths (and ``params``) are relative to the expected file's directory. A metric regresses when
``fresh > expected * (1 + rel) + abs_deg``; per-log or per-method ``"tolerance"`` objects override
the file's. Improvements pass (and are listed, so ``--update`` can record them).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from tiltlog.errors import ParamsError

__all__ = ["CheckResult", "Finding", "read_expected", "compare", "expected_entry", "DEFAULT_TOLERANCE"]

DEFAULT_TOLERANCE = {"rel": 0.05, "abs_deg": 0.02}
METRICS = ("rms_deg", "max_deg")


@dataclass(frozen=True)
class Finding:
    """One metric of one method of one log compared with its expectation."""

    log: str
    method: str
    metric: str
    expected: float
    fresh: float | None
    limit: float

    @property
    def regressed(self) -> bool:
        return self.fresh is None or not math.isfinite(self.fresh) or self.fresh > self.limit

    @property
    def improved(self) -> bool:
        return not self.regressed and self.fresh < self.expected - (self.limit - self.expected)

    def describe(self) -> str:
        fresh = "missing" if self.fresh is None else f"{self.fresh:.4f}"
        return f"{self.log}: {self.method}.{self.metric} = {fresh} deg, expected {self.expected:.4f} (limit {self.limit:.4f})"


@dataclass(frozen=True)
class CheckResult:
    """All findings; ``ok`` when none regressed."""

    findings: tuple[Finding, ...]

    @property
    def regressions(self) -> list[Finding]:
        return [f for f in self.findings if f.regressed]

    @property
    def improvements(self) -> list[Finding]:
        return [f for f in self.findings if f.improved]

    @property
    def ok(self) -> bool:
        return not self.regressions


def read_expected(path: str | os.PathLike) -> dict:
    """Read and validate ``expected.json``."""
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except FileNotFoundError:
        raise ParamsError(f"{path}: no such expected-metrics file (create it with `tiltlog check --update`)") from None
    except json.JSONDecodeError as exc:
        raise ParamsError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(data, dict) or not isinstance(data.get("logs"), dict):
        raise ParamsError(f"{path}: expected an object with a 'logs' object")
    for name, entry in data["logs"].items():
        if not isinstance(entry, dict) or not isinstance(entry.get("methods"), dict):
            raise ParamsError(f"{path}: log {name!r} needs a 'methods' object")
    return data


def _tol(*levels: Mapping | None) -> dict:
    tol = dict(DEFAULT_TOLERANCE)
    for lv in levels:
        if lv and isinstance(lv.get("tolerance"), dict):
            tol.update(lv["tolerance"])
    return tol


def compare(expected: dict, fresh: Mapping[str, Mapping[str, Mapping[str, float | None]]]) -> CheckResult:
    """Compare ``fresh[log][method][metric]`` with the expectations.

    Parameters
    ----------
    expected : dict
        As returned by :func:`read_expected`.
    fresh : Mapping
        Fresh metrics per log name (as in the file), per method, per metric.
    """
    findings = []
    for log, entry in expected["logs"].items():
        got = fresh.get(log, {})
        for method, metrics in entry["methods"].items():
            tol = _tol(expected, entry, metrics)
            for metric in METRICS:
                if metric not in metrics:
                    continue
                exp = float(metrics[metric])
                limit = exp * (1 + float(tol["rel"])) + float(tol["abs_deg"])
                value = got.get(method, {}).get(metric)
                findings.append(Finding(log, method, metric, exp, value, limit))
    return CheckResult(tuple(findings))


def expected_entry(methods: Mapping[str, Mapping[str, float | None]], skip_s: float, params: str | None) -> dict:
    """An ``expected.json`` log entry from fresh metrics (for ``--update``)."""
    return {
        "skip_s": skip_s,
        "params": params,
        "methods": {
            m: {k: round(float(v[k]), 6) for k in METRICS if v.get(k) is not None} for m, v in methods.items()
        },
    }


def resolve(base: Path, rel: str) -> Path:
    """A path from ``expected.json``, relative to its directory."""
    p = Path(rel)
    return p if p.is_absolute() else base / p
