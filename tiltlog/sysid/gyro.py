"""Gyro sanity: bias (rest segments, whole log), saturation, sign and unit checks, as typed findings.

Nothing here corrects the gyro silently. What the checks find is typed (``gyro.sign``,
``gyro.unit``, ``gyro.scale``, ``gyro.saturation``, ``gyro.bias_unknown``), and the severity matches
the evidence: only a flipped sign or a *unit-like* ratio to the reference blocks a recommendation
(``"block"``) -- pi/180 or 180/pi (rad/s and deg/s confused), or an LSB sensitivity of the common MEMS
gyros (:data:`LSB_PER_DPS`: a raw count read as deg/s, or as rad/s) -- and its finding names the one
``--unit`` that fixes it, computed from the unit the gyro was read in (:func:`unit_fix`), the sign
included (never two fixes at once). A scale within 0.5-2 that is no unit's is a real scale factor
(a real MPU6050 reads 0.89-0.92): it warns when its 90 % interval excludes 1 by a margin, and
``model`` divides it out (:attr:`~tiltlog.sysid.gyro_scale.GyroScale.correction`).

Bias convention: the bias is what the *logged* gyro reads on top of the true rate,
``gyro = rate + bias`` (paper eq. 1), in the log's deg/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from tiltlog.findings import Finding, blocking, texts
from tiltlog.sysid.gyro_scale import GyroScale
from tiltlog.sysid.signals import Prepared, central_rate

__all__ = ["GyroCheck", "check_gyro", "find_rest", "unit_warning", "unit_findings", "unit_fix", "LSB_PER_DPS",
           "SCALE_MARGIN", "gyro_unit"]

_RAD = 180.0 / math.pi
_REST_BLOCK_S = 1.0
#: Sensitivities (LSB per deg/s) of the common MEMS gyros' ranges: MPU-6050 / MPU-9250 / ICM-20948
#: at +-250, 500, 1000, 2000 deg/s, and the ITG-3200's 14.375.
LSB_PER_DPS = (131.0, 65.5, 32.8, 16.4, 14.375)
#: A ratio outside 0.5-2 is a unit's, not a scale factor's: the nearest unit's ratio within this factor is named
#: (a sensitivity's tolerance and a real scale error of ~10 % fit; 65.5 and 57.3 LSB-like ratios stay apart).
_UNIT_MATCH = 1.12
#: The gyro-scale warning needs the 90 % interval to exclude 1 by this much (a scale off by under 2 % is no news).
SCALE_MARGIN = 0.02
#: Without an interval (no encoder: the ratio from the tilt's fitted gain), a ratio in here is not said.
_NO_INTERVAL_OK = (0.8, 1.25)


@dataclass(frozen=True)
class GyroCheck:
    """What the log says about its gyro.

    Attributes
    ----------
    bias_dps : float
        Best bias estimate (deg/s): against d(encoder)/dt over the whole log when there is an
        encoder; else from rest segments; else from the tilt's net change (unsaturated logs);
        NaN when none applies.
    bias_rest_dps : float or None
        Mean gyro over the detected rest segments, None when fewer than 2 s of rest.
    rest_fraction : float
        Fraction of the log detected as rest.
    saturation_fraction : float
        Fraction of gyro samples at the clipping level.
    saturation_dps : float or None
        The clipping level.
    sign_ok : bool
        False when the gyro is anti-correlated with the reference rate.
    unit_ratio : float
        |gyro| / |reference rate| (1 for a consistent log; ~1/57.3 for rad/s read as deg/s).
    findings : tuple of Finding
        What the checks found (codes ``gyro.*``).
    bias_source : str
        ``"encoder"``, ``"rest"``, ``"tilt"`` or ``"none"``.
    scale : GyroScale or None
        The scale against the encoder the ratio came from (integrated increments, with its interval).
    """

    bias_dps: float
    bias_rest_dps: float | None
    rest_fraction: float
    saturation_fraction: float
    saturation_dps: float | None
    sign_ok: bool
    unit_ratio: float
    findings: tuple[Finding, ...] = ()
    bias_source: str = "none"
    scale: GyroScale | None = None

    @property
    def warnings(self) -> tuple[str, ...]:
        """The findings' sentences."""
        return texts(self.findings)

    @property
    def unit_problems(self) -> tuple[Finding, ...]:
        """The findings that block every fused result (a flipped sign, a unit-like ratio)."""
        return blocking(self.findings)


def gyro_unit(log) -> str | None:
    """The unit the gyro of ``log`` (a :class:`~tiltlog.log.Log`) was read in; None when the log does not say."""
    info = getattr(log, "channels", {}).get("gyro")
    return (getattr(info, "unit", "") or "deg/s") if info is not None else None


def find_rest(prep: Prepared) -> np.ndarray:
    """Rest blocks (1 s) of a decimated log: encoder (or tilt) still and gyro quiet.

    Returns
    -------
    numpy.ndarray
        Boolean, one entry per whole block.
    """
    nb = max(1, int(round(_REST_BLOCK_S * prep.rate_hz)))
    m = prep.n_samples // nb
    if m < 3:
        return np.zeros(max(m, 0), dtype=bool)

    def blocks(a):
        return a[: m * nb].reshape(m, nb)

    g = blocks(prep.gyro_dps)
    g_std = g.std(axis=1)
    floor = float(np.percentile(g_std, 10))
    rest = (g_std <= max(3.0 * floor, 0.05)) & (g_std <= 2.0) & ~blocks(prep.gyro_bad).any(axis=1)
    rest &= np.ptp(blocks(prep.tilt_deg), axis=1) <= 0.5
    if prep.encoder_deg is not None:
        rest &= np.ptp(blocks(prep.encoder_deg), axis=1) <= 0.1
    # keep blocks whose neighbours rest too (no motion leaking in at the edges)
    inner = rest.copy()
    inner[1:] &= rest[:-1]
    inner[:-1] &= rest[1:]
    return inner


def _flip(unit: str) -> str:
    return unit[1:] if unit.startswith("-") else "-" + unit


def _unit_factor(unit: str) -> float:
    """deg/s per unit of a gyro unit (``deg/s`` 1, ``rad/s`` 57.3, ``lsb:S`` 1/S), its sign left out."""
    base = unit.lstrip("+-")
    if base == "rad/s":
        return _RAD
    if base.startswith("lsb:"):
        try:
            return 1.0 / float(base[4:])
        except ValueError:
            return 1.0
    return 1.0


def _candidates(unit: str | None):
    """``(unit, the ratio to the reference it explains)`` for a gyro read in ``unit`` (None: not known)."""
    here = _unit_factor(unit or "deg/s")
    named = [("deg/s", 1.0), ("rad/s", _RAD)] + [(f"lsb:{s:g}", 1.0 / s) for s in LSB_PER_DPS]
    out = [(name, here / f) for name, f in named if name != (unit or "deg/s").lstrip("+-")]
    if unit is None:  # read in an unknown unit: 57.3x is deg/s read as rad/s
        out.append(("deg/s", _RAD))
    return out


def unit_fix(ratio: float, sign_ok: bool, unit: str | None = "deg/s") -> str | None:
    """The gyro unit that makes a gyro read in ``unit`` agree with its reference (None: no unit does).

    ``ratio`` is |gyro| / |reference rate| as read. The unit named is the one whose conversion
    explains that ratio (within :data:`_UNIT_MATCH`, the nearest), with the sign flipped when
    ``sign_ok`` is False: ``unit_fix(131, True)`` is ``"lsb:131"``, ``unit_fix(1/57.3, False)`` is
    ``"-rad/s"``, ``unit_fix(57.3, True, "rad/s")`` is ``"deg/s"``. ``unit`` None (a log without
    channel information) is taken as deg/s that may have been read as rad/s.
    """
    if not (np.isfinite(ratio) and ratio > 0):
        return None
    name, r = min(_candidates(unit), key=lambda c: abs(math.log(c[1] / ratio)))
    if abs(math.log(r / ratio)) > math.log(_UNIT_MATCH):
        return None
    negative = (unit or "").startswith("-") != (not sign_ok)
    return ("-" if negative else "") + name


def unit_findings(ratio: float, sign_ok: bool, reference: str, unit: str | None = "deg/s",
                  scale: GyroScale | None = None) -> tuple[Finding, ...]:
    """The sign / unit / scale findings for a gyro read in ``unit`` whose ratio to the reference is ``ratio``.

    One blocking finding at most, naming one fix: a unit-like ratio (outside 0.5-2) with the sign
    folded into its fix, else a flipped sign alone. A ratio within 0.5-2 is a scale factor: a
    ``gyro.scale`` warning when ``scale``'s interval (or, without one, the ratio) is off by more than
    :data:`SCALE_MARGIN`.
    """
    rate = f"d({reference})/dt"
    if np.isfinite(ratio) and ratio > 0 and not 0.5 <= ratio <= 2.0:
        fix = unit_fix(ratio, sign_ok, unit)
        how = f"{ratio:.3g}x more than" if ratio >= 1 else f"{1 / ratio:.3g}x less than"
        flip = "" if sign_ok else ", and turns the other way"
        if fix is None:
            return (Finding("gyro.unit", "block", "gyro",
                            f"gyro reads {how} {rate}{flip}: no unit explains that ratio; check the gyro's scale "
                            f"factor or unit (--unit gyro=lsb:S for a raw count, S in LSB per deg/s)"),)
        base = fix.lstrip("-")
        if base.startswith("lsb:"):
            why = f"a raw count of {base[4:]} LSB per deg/s"
        elif base == "rad/s":
            why = "in rad/s"
        else:
            why = "in deg/s"
        return (Finding("gyro.unit", "block", "gyro",
                        f"gyro reads {how} {rate}{flip}: it is {why}{'' if unit is None else ', not ' + unit}; "
                        f"read it with --unit gyro={fix}",
                        f"--unit gyro={fix}"),)
    out = []
    if not sign_ok:
        fix = _flip(unit or "deg/s")
        out.append(Finding("gyro.sign", "block", "gyro",
                           f"gyro is anti-correlated with {rate}: its sign is flipped; read it with --unit gyro={fix}",
                           f"--unit gyro={fix}"))
    if scale is not None:
        lo, hi = sorted((abs(scale.interval[0]), abs(scale.interval[1])))
        magnitude = GyroScale(abs(scale.scale), (lo, hi))   # a flipped sign is said apart
        off = magnitude.excludes(1.0 - SCALE_MARGIN, 1.0 + SCALE_MARGIN)
        value = f"{magnitude.scale:.3f}x {rate} (90 %: {lo:.3f}-{hi:.3f})"
    else:
        off = bool(np.isfinite(ratio) and not _NO_INTERVAL_OK[0] <= ratio <= _NO_INTERVAL_OK[1])
        value = f"{ratio:.2f}x {rate}"
    if off:
        applied = (f"`model` divides it out (fuse --gyro-scale {abs(scale.scale):.4g} for any method)"
                   if scale is not None and scale.significant else "not applied (no interval)")
        out.append(Finding("gyro.scale", "warn", "gyro",
                           f"gyro scale is {value}: check the gyro's scale factor; {applied}"))
    return tuple(out)


def unit_warning(ratio: float, sign_ok: bool, reference: str, unit: str | None = None) -> str | None:
    """The unit or scale sentence for a gyro whose scale against the reference is ``ratio`` (None if fine).

    The text of :func:`unit_findings`'s ``gyro.unit`` / ``gyro.scale`` finding (a flipped sign alone is
    not said here).
    """
    return next((f.text for f in unit_findings(ratio, sign_ok, reference, unit) if f.code != "gyro.sign"), None)


def _regress_on_encoder(prep: Prepared) -> tuple[float, float]:
    """Slope and intercept of ``gyro = a * d(encoder)/dt + b`` over unsaturated samples."""
    fs = prep.rate_hz
    sos = signal.butter(2, min(10.0, 0.4 * fs), fs=fs, output="sos")
    g = signal.sosfiltfilt(sos, prep.gyro_dps)
    r = signal.sosfiltfilt(sos, central_rate(prep.encoder_deg, fs))
    ok = ~prep.gyro_bad
    if ok.sum() < 10 or np.ptp(r[ok]) == 0:
        return float("nan"), float(np.mean(prep.gyro_dps[ok])) if ok.any() else float("nan")
    a, b = np.linalg.lstsq(np.column_stack([r[ok], np.ones(ok.sum())]), g[ok], rcond=None)[0]
    return float(a), float(b)


def check_gyro(prep: Prepared, tilt_gain: float | None = None, tilt_sign: int = 1, *,
               scale: GyroScale | None = None, unit: str | None = None) -> GyroCheck:
    """Bias, saturation, sign and unit of the gyro.

    Parameters
    ----------
    prep : Prepared
        The decimated log.
    tilt_gain : float or None
        Without an encoder: the fitted gain of tilt against the gyro-integrated angle
        (sign and ratio come from it); None to use ``tilt_sign`` only.
    tilt_sign : int
        Without an encoder and without a fit: the sign of the tilt-gyro correlation.
    scale : GyroScale or None
        With an encoder: the scale from integrated increments
        (:func:`tiltlog.sysid.gyro_scale.estimate_gyro_scale`); sign and ratio come from it (a
        stepped or held reference does not bias it). None: a regression on the encoder's rate.
    unit : str or None
        The unit the gyro was read in (:func:`gyro_unit`), for the fix; None: not known (deg/s, perhaps
        read as rad/s).

    Returns
    -------
    GyroCheck
    """
    findings: list[Finding] = []
    rest = find_rest(prep)
    nb = max(1, int(round(_REST_BLOCK_S * prep.rate_hz)))
    bias_rest = None
    if rest.sum() * _REST_BLOCK_S >= 2.0:
        g = prep.gyro_dps[: rest.size * nb].reshape(rest.size, nb)
        bias_rest = float(g[rest].mean())
    rest_fraction = float(rest.mean()) if rest.size else 0.0

    if prep.encoder_deg is not None:
        reference = "encoder"
        a, b = _regress_on_encoder(prep)
        if scale is not None and np.isfinite(scale.scale):
            a = scale.scale
        sign_ok = bool(not np.isfinite(a) or a > 0)
        ratio = abs(a)
        bias, source = b, "encoder"
    else:
        reference = "tilt"
        scale = None
        if tilt_gain is not None and np.isfinite(tilt_gain) and tilt_gain != 0:
            sign_ok, ratio = tilt_gain > 0, 1.0 / abs(tilt_gain)
        else:
            sign_ok, ratio = tilt_sign > 0, float("nan")
        if bias_rest is not None:
            bias, source = bias_rest, "rest"
        elif prep.saturation_fraction == 0.0 and prep.n_samples > 1:
            dur = prep.n_samples / prep.rate_hz
            bias = float(np.mean(prep.gyro_dps) - (prep.tilt_deg[-1] - prep.tilt_deg[0]) / dur)
            source = "tilt"
        else:
            bias, source = float("nan"), "none"
            findings.append(Finding("gyro.bias_unknown", "warn", "gyro",
                                    "gyro bias unknown: no encoder, no rest segment and a saturated gyro"))

    findings.extend(unit_findings(ratio, sign_ok, reference, unit, scale))
    if prep.saturation_fraction > 0:
        level = "its clipping level" if prep.saturation_dps is None else f"{prep.saturation_dps:.4g} deg/s"
        findings.append(Finding(
            "gyro.saturation", "info", "gyro",
            f"gyro saturates at {level} in {100 * prep.saturation_fraction:.2g} % "
            f"of the samples; identification leaves those stretches out (`model` rebuilds them when it fuses)"))
    return GyroCheck(
        bias_dps=float(bias),
        bias_rest_dps=bias_rest,
        rest_fraction=rest_fraction,
        saturation_fraction=float(prep.saturation_fraction),
        saturation_dps=prep.saturation_dps,
        sign_ok=bool(sign_ok),
        unit_ratio=float(ratio),
        findings=tuple(findings),
        bias_source=source,
        scale=scale,
    )
