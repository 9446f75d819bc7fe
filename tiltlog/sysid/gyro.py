"""Gyro sanity: bias (rest segments, whole log), saturation, sign and unit checks.

Everything here *warns*; nothing corrects the gyro silently. A warning names the
``--unit`` option that would fix the reading (e.g. ``--unit gyro=rad/s``).

Bias convention: the bias is what the *logged* gyro reads on top of the true rate,
``gyro = rate + bias`` (paper eq. 1), in the log's deg/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from tiltlog.sysid.signals import Prepared, central_rate

__all__ = ["GyroCheck", "check_gyro", "find_rest", "unit_warning"]

_RAD = 180.0 / math.pi
_REST_BLOCK_S = 1.0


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
    warnings : tuple of str
        One sentence each.
    bias_source : str
        ``"encoder"``, ``"rest"``, ``"tilt"`` or ``"none"``.
    """

    bias_dps: float
    bias_rest_dps: float | None
    rest_fraction: float
    saturation_fraction: float
    saturation_dps: float | None
    sign_ok: bool
    unit_ratio: float
    warnings: tuple[str, ...] = ()
    bias_source: str = "none"

    @property
    def unit_problems(self) -> tuple[str, ...]:
        """The sign / unit / scale warnings: while any holds, no fused result can be trusted."""
        reference = "encoder" if self.bias_source == "encoder" else "tilt"
        out = []
        if not self.sign_ok:
            out.append(f"gyro is anti-correlated with d({reference})/dt: its sign looks flipped; "
                       f"read it with --unit gyro=-deg/s (or -rad/s)")
        w = unit_warning(self.unit_ratio, self.sign_ok, reference)
        if w:
            out.append(w)
        return tuple(out)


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


def unit_warning(ratio: float, sign_ok: bool, reference: str) -> str | None:
    """The warning for a gyro whose scale against the reference is ``ratio`` (None if fine)."""
    minus = "" if sign_ok else "-"
    if not np.isfinite(ratio) or ratio <= 0:
        return None
    if 1 / (3 * _RAD) < ratio < 3 / _RAD:
        return (
            f"gyro reads about {1 / ratio:.0f}x less than d({reference})/dt: it is probably in rad/s "
            f"read as deg/s; read it with --unit gyro={minus}rad/s"
        )
    if _RAD / 3 < ratio < 3 * _RAD:
        return (
            f"gyro reads about {ratio:.0f}x more than d({reference})/dt: it is probably in deg/s "
            f"read as rad/s; read it with --unit gyro={minus}deg/s"
        )
    if not 0.8 <= ratio <= 1.25:
        return f"gyro scale is {ratio:.2f}x d({reference})/dt: check the gyro's scale factor or unit"
    return None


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


def check_gyro(prep: Prepared, tilt_gain: float | None = None, tilt_sign: int = 1) -> GyroCheck:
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

    Returns
    -------
    GyroCheck
    """
    warnings = []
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
        sign_ok = bool(not np.isfinite(a) or a > 0)
        ratio = abs(a)
        bias, source = b, "encoder"
    else:
        reference = "tilt"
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
            warnings.append("gyro bias unknown: no encoder, no rest segment and a saturated gyro")

    if not sign_ok:
        warnings.append(
            f"gyro is anti-correlated with d({reference})/dt: its sign looks flipped; "
            f"read it with --unit gyro=-deg/s (or -rad/s)"
        )
    w = unit_warning(ratio, sign_ok, reference)
    if w:
        warnings.append(w)
    if prep.saturation_fraction > 0:
        level = "its clipping level" if prep.saturation_dps is None else f"{prep.saturation_dps:.4g} deg/s"
        warnings.append(
            f"gyro saturates at {level} in {100 * prep.saturation_fraction:.2g} % "
            f"of the samples; identification leaves those stretches out (`model` rebuilds them when it fuses)"
        )
    return GyroCheck(
        bias_dps=float(bias),
        bias_rest_dps=bias_rest,
        rest_fraction=rest_fraction,
        saturation_fraction=float(prep.saturation_fraction),
        saturation_dps=prep.saturation_dps,
        sign_ok=bool(sign_ok),
        unit_ratio=float(ratio),
        warnings=tuple(warnings),
        bias_source=source,
    )
