"""``tiltlog check``: compare fresh metrics of sample logs with golden ones (a CI regression gate).

``expected.json`` (format 2)::

    {
      "format": 2,
      "tolerance": {"rel": 0.05, "abs_deg": 0.02, "delay_abs_s": 0.01, "delay_rel": 0.05,
                    "bandwidth_rel": 0.1, "bandwidth_abs_hz": 0.01},
      "logs": {
        "swing.csv": {"skip_s": 2.0, "params": null,
                      "channels": {"map": {"gyro": "/imu/data.angular_velocity.y"}, "unit": {},
                                   "rate_hz": null, "time_source": null},
                      "identified": {"delay_s": 0.2, "group_delay_s": 0.5, "bandwidth_hz": 0.74,
                                     "family": "moving_average"},
                      "methods": {"paper": {"rms_deg": 1.23, "max_deg": 4.56}, ...}},
        ...
      }
    }

Log paths (and ``params``) are relative to the expected file's directory. ``channels`` holds the
channel options the log is read with (``--map``, ``--unit``, ``--rate``, ``--time-source``); a file
without it (format 1) reads every log with the defaults. An error metric regresses when
``fresh > expected * (1 + rel) + abs_deg`` (improvements pass, and are listed so ``--update`` can
record them). The identification is gated both ways -- a delay or bandwidth that moved is a change
of the identification, not an improvement: ``|fresh - expected| <= delay_abs_s + delay_rel * expected``
for the pure and group delay, ``<= bandwidth_abs_hz + bandwidth_rel * expected`` for the bandwidth,
and the model family must be the same. An entry without ``identified`` (format 1, or a log whose
identification comes from its ``params`` file) gates the error metrics only. Per-log or per-method
``"tolerance"`` objects override the file's.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from tiltlog.errors import ParamsError

__all__ = [
    "CheckResult", "Finding", "IdentFinding", "read_expected", "compare", "expected_entry", "channel_entry",
    "identified_entry", "DEFAULT_TOLERANCE", "FORMAT",
]

FORMAT = 2
DEFAULT_TOLERANCE = {"rel": 0.05, "abs_deg": 0.02, "delay_abs_s": 0.01, "delay_rel": 0.05,
                     "bandwidth_rel": 0.1, "bandwidth_abs_hz": 0.01}
METRICS = ("rms_deg", "max_deg")
#: The gated figures of the identification: name -> (unit, tolerance keys (abs, rel)).
IDENT_FIGURES = {
    "delay_s": ("s", "delay_abs_s", "delay_rel"),
    "group_delay_s": ("s", "delay_abs_s", "delay_rel"),
    "bandwidth_hz": ("Hz", "bandwidth_abs_hz", "bandwidth_rel"),
}
_NO_CHANNELS = {"map": {}, "unit": {}, "rate_hz": None, "time_source": None}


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
class IdentFinding:
    """One figure of one log's identification compared with its expectation (two-sided)."""

    log: str
    quantity: str
    expected: float | str | None
    fresh: float | str | None
    tolerance: float = 0.0
    unit: str = ""

    @property
    def regressed(self) -> bool:
        if isinstance(self.expected, str) or isinstance(self.fresh, str):
            return self.expected != self.fresh
        if self.expected is None or self.fresh is None:
            return (self.expected is None) != (self.fresh is None)
        if not math.isfinite(self.fresh):
            return True
        return abs(self.fresh - self.expected) > self.tolerance

    @property
    def improved(self) -> bool:
        return False

    def describe(self) -> str:
        def show(v):
            return "none" if v is None else (v if isinstance(v, str) else f"{v:.4g} {self.unit}")

        tol = "" if isinstance(self.expected, str) or self.expected is None else f" (tolerance +-{self.tolerance:.3g} {self.unit})"
        return f"{self.log}: identified {self.quantity} = {show(self.fresh)}, expected {show(self.expected)}{tol}"


@dataclass(frozen=True)
class CheckResult:
    """All findings; ``ok`` when none regressed."""

    findings: tuple[Finding | IdentFinding, ...]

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
        ch = entry.get("channels")
        if ch is None:  # format 1: the default channels
            entry["channels"] = {k: (dict(v) if isinstance(v, dict) else v) for k, v in _NO_CHANNELS.items()}
        elif not (isinstance(ch, dict) and isinstance(ch.get("map", {}), dict) and isinstance(ch.get("unit", {}), dict)):
            raise ParamsError(f"{path}: log {name!r}: 'channels' must be an object with 'map' and 'unit' objects")
        elif ch.get("decimal") not in (None, ".", ","):
            raise ParamsError(f"{path}: log {name!r}: 'channels.decimal' must be '.', ',' or absent")
        else:
            entry["channels"] = {**_NO_CHANNELS, **{k: v for k, v in ch.items() if k != "decimal" or v is not None}}
        ident = entry.get("identified")
        if ident is not None and not isinstance(ident, dict):
            raise ParamsError(f"{path}: log {name!r}: 'identified' must be an object or null")
    return data


def _tol(*levels: Mapping | None) -> dict:
    tol = dict(DEFAULT_TOLERANCE)
    for lv in levels:
        if lv and isinstance(lv.get("tolerance"), dict):
            tol.update(lv["tolerance"])
    return tol


def compare(
    expected: dict,
    fresh: Mapping[str, Mapping[str, Mapping[str, float | None]]],
    fresh_identified: Mapping[str, Mapping[str, float | str | None] | None] | None = None,
) -> CheckResult:
    """Compare ``fresh[log][method][metric]`` (and the identification) with the expectations.

    Parameters
    ----------
    expected : dict
        As returned by :func:`read_expected`.
    fresh : Mapping
        Fresh metrics per log name (as in the file), per method, per metric.
    fresh_identified : Mapping, optional
        Per log name, the fresh :func:`identified_entry` (None when the log could not be
        identified). Logs whose entry has an ``identified`` object are gated on it.
    """
    findings: list[Finding | IdentFinding] = []
    for log, entry in expected["logs"].items():
        exp_id = entry.get("identified")
        if isinstance(exp_id, dict) and fresh_identified is not None:
            got_id = fresh_identified.get(log) or {}
            tol = _tol(expected, entry)
            if "family" in exp_id:
                findings.append(IdentFinding(log, "model family", exp_id["family"], got_id.get("family")))
            for q, (unit, abs_key, rel_key) in IDENT_FIGURES.items():
                if q not in exp_id:
                    continue
                e = exp_id[q]
                e = None if e is None else float(e)
                allowed = float(tol[abs_key]) + float(tol[rel_key]) * abs(e or 0.0)
                findings.append(IdentFinding(log, q, e, got_id.get(q), allowed, unit))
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


def channel_entry(map_items=(), unit_items=(), rate_hz: float | None = None, time_source: str | None = None,
                  decimal: str | None = None) -> dict:
    """The ``channels`` object of an entry from the raw ``--map`` / ``--unit`` items and options.

    ``decimal`` (``--decimal``) is stored only when given, so entries recorded without it keep their form.
    """

    def pairs(items):
        return {k.strip(): v.strip() for k, v in (i.split("=", 1) for i in items if "=" in i)}

    out = {"map": pairs(map_items), "unit": pairs(unit_items),
           "rate_hz": None if rate_hz is None else float(rate_hz), "time_source": time_source}
    if decimal is not None:
        out["decimal"] = decimal
    return out


def identified_entry(identified) -> dict | None:
    """The ``identified`` object of an entry from a :class:`tiltlog.paramset.Identified` (None: none)."""
    if identified is None:
        return None
    s = identified.sensor
    bw = float(s.bandwidth_hz)
    return {"delay_s": round(float(s.delay_s), 6), "group_delay_s": round(float(s.group_delay_s), 6),
            "bandwidth_hz": round(bw, 6) if math.isfinite(bw) else None, "family": s.kind}


def expected_entry(methods: Mapping[str, Mapping[str, float | None]], skip_s: float, params: str | None,
                   channels: Mapping | None = None, identified: Mapping | None = None) -> dict:
    """An ``expected.json`` log entry from fresh metrics (for ``--update``)."""
    return {
        "skip_s": skip_s,
        "params": params,
        "channels": dict(channels) if channels is not None else {k: (dict(v) if isinstance(v, dict) else v)
                                                                  for k, v in _NO_CHANNELS.items()},
        "identified": dict(identified) if identified is not None else None,
        "methods": {
            m: {k: round(float(v[k]), 6) for k in METRICS if v.get(k) is not None} for m, v in methods.items()
        },
    }


def resolve(base: Path, rel: str) -> Path:
    """A path from ``expected.json``, relative to its directory."""
    p = Path(rel)
    return p if p.is_absolute() else base / p
