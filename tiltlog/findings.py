"""Findings: what a check found, as a typed record with a code (words are made at the edge).

A :class:`Finding` is one fact a check established about a log -- a gyro read in the wrong unit,
a tilt and an encoder swapped, a tilt sensor that repeats its values -- with

* ``code``: a stable dotted name (``gyro.unit``, ``map.swap_tilt_encoder``, ...) that code tests
  and that ``--json`` / ``metrics.json`` carry (:data:`CODES` lists them all with their meaning);
* ``severity``: ``"block"`` (no fused result can be trusted until it is fixed: ``report``
  recommends nothing, ``fuse`` exits 2 unless ``--force``), ``"warn"`` (the result stands, with a
  caveat) or ``"info"``;
* ``channel``: the channel it is about (``"gyro"``, ``"tilt"``, ``"encoder"``, ``"time"``, or
  ``""`` for the log);
* ``text``: the sentence a user reads (already naming the fix);
* ``fix``: the exact option(s) that fix it (``"--unit gyro=lsb:131"``,
  ``"--map tilt=enc --map encoder=tilt"``), or ``""``.

Code never finds a fact again by reading ``text``: it tests ``code`` and ``severity``. No heavy
imports here (no numpy): every layer may use it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

__all__ = ["Finding", "SEVERITIES", "CODES", "blocking", "texts", "findings_dicts", "with_code"]

#: Severities, the strongest first.
SEVERITIES = ("block", "warn", "info")

#: Every code a check emits, and what it means.
CODES = {
    "gyro.sign": "the gyro turns the other way than the reference: its sign is flipped",
    "gyro.unit": "the gyro's ratio to the reference is a unit's (pi/180, 180/pi, an LSB sensitivity)",
    "gyro.scale": "the gyro's scale against the reference is off (not a unit's ratio); applied when known",
    "gyro.saturation": "the gyro clips at its range",
    "gyro.bias_unknown": "no way to estimate the gyro's bias",
    "map.swap_tilt_encoder": "the tilt and encoder columns look swapped",
    "map.swap_gyro_encoder": "the gyro and encoder columns look swapped",
    "tilt.unit": "the tilt's ratio to the encoder is a unit's (pi/180 or 180/pi)",
    "tilt.sign": "the tilt turns the other way than the encoder: its sign is flipped",
    "tilt.gain": "the tilt reads a gain against the encoder clearly away from 1",
    "tilt.leads": "the tilt leads the reference (a reference that lags, or swapped channels)",
    "sysid.delay_lag_split": "pure delay and lag cannot be told apart in the excited band",
}


@dataclass(frozen=True)
class Finding:
    """One fact a check found about a log.

    Attributes
    ----------
    code : str
        Stable dotted name, one of :data:`CODES`.
    severity : {"block", "warn", "info"}
        ``block``: no fused result is trustworthy until it is fixed.
    channel : str
        The channel it is about, or ``""``.
    text : str
        The sentence for a user (it names the fix).
    fix : str
        The exact option(s) that fix it, or ``""``.
    """

    code: str
    severity: str
    channel: str
    text: str
    fix: str = ""

    def __post_init__(self) -> None:
        if self.severity not in SEVERITIES:
            raise ValueError(f"severity {self.severity!r} is not one of {SEVERITIES}")
        if self.code not in CODES:
            raise ValueError(f"unknown finding code {self.code!r}")

    def __str__(self) -> str:
        return self.text

    @property
    def blocks(self) -> bool:
        """True for a finding that blocks every fused result (``severity == "block"``)."""
        return self.severity == "block"

    def to_dict(self) -> dict:
        """``{"code", "severity", "channel", "fix", "text"}``, for ``--json`` and ``metrics.json``."""
        return {"code": self.code, "severity": self.severity, "channel": self.channel, "fix": self.fix,
                "text": self.text}

    @classmethod
    def from_dict(cls, d: dict) -> "Finding":
        """The finding back from :meth:`to_dict`."""
        return cls(str(d["code"]), str(d["severity"]), str(d.get("channel", "")), str(d.get("text", "")),
                   str(d.get("fix", "")))


def blocking(findings: Iterable[Finding]) -> tuple[Finding, ...]:
    """The findings that block a recommendation."""
    return tuple(f for f in findings if f.blocks)


def texts(findings: Iterable[Finding]) -> tuple[str, ...]:
    """Their sentences, in order."""
    return tuple(f.text for f in findings)


def findings_dicts(findings: Iterable[Finding]) -> list[dict]:
    """Their ``to_dict`` forms, in order."""
    return [f.to_dict() for f in findings]


def with_code(findings: Iterable[Finding], code: str) -> Finding | None:
    """The first finding with ``code``, or None."""
    return next((f for f in findings if f.code == code), None)
