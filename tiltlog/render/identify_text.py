"""The human-readable table ``tiltlog identify`` prints, from ``Identification.to_dict()``."""

from __future__ import annotations

__all__ = ["format_identification"]


def _g(d: dict, key: str, spec: str = ".4g", scale: float = 1.0, unit: str = "") -> str:
    v = d.get(key)
    if v is None:
        return "-"
    return f"{format(v * scale, spec)}{unit}"


def _iv(d: dict, key: str, spec: str = ".3g", scale: float = 1.0, unit: str = "") -> str:
    """``  [90 %: lo-hi unit]`` for a figure with an interval, else ''."""
    r = (d.get("intervals") or {}).get(key)
    if not r or r[0] is None or r[1] is None:
        return ""
    return f"  [90 %: {format(r[0] * scale, spec)}-{format(r[1] * scale, spec)}{unit}]"


def _gyro_scale(d: dict) -> str:
    g = d.get("gyro_scale")
    if g is None or d.get("gyro_scale_low") is None:
        return "-"
    what = ("off: `model` divides it out" if d.get("gyro_scale_correction", 1.0) != 1.0
            else "1 within its interval: left alone")
    return f"{g:.4f}x the encoder's rate  [90 %: {d['gyro_scale_low']:.4f}-{d['gyro_scale_high']:.4f}] ({what})"


def format_identification(d: dict, label: str = "") -> str:
    """Render the identification summary (pure vs group delay kept distinct, 90 % intervals beside)."""
    model = d.get("model") or {}
    params = ", ".join(f"{k} = {v:.4g}" for k, v in model.items()
                       if k not in ("kind", "delay_s", "accel_s2") and isinstance(v, (int, float)))
    accel = float(model.get("accel_s2") or 0.0)
    band = d.get("excited_band_hz")
    lag_ivs = "".join(_iv(d, k).replace("[90 %:", f"[{k}:") for k in model if k not in ("kind", "delay_s", "accel_s2"))
    held = d.get("family_equivalent")
    rows = [
        ("log", label or "-"),
        ("base rate", _g(d, "sample_rate_hz", ".6g", unit=" Hz")),
        ("excited band", "-" if not band else f"{band[0]:.3g}-{band[1]:.3g} Hz (coherence significant)"),
        ("sensor model", f"{model.get('kind', '-').replace('_', ' ')}" + (f" ({params})" if params else "") + " + pure delay"
         + (f"  90 %{lag_ivs}" if lag_ivs else "")),
        ("family chosen by", "held-out prediction (5 blocks in time); as good: " + ", ".join(held)
         if held else "fit quality (BIC)"),
        ("pure delay", f"{_g(d, 'delay_s', '.1f', 1e3, ' ms')}  = N {d.get('delay_samples', '-')} samples"
         + _iv(d, "delay_s", ".1f", 1e3, " ms")),
        ("group delay (low freq.)", f"{_g(d, 'group_delay_s', '.1f', 1e3, ' ms')}  = {d.get('group_delay_samples', '-')} samples"
         + _iv(d, "group_delay_s", ".1f", 1e3, " ms")),
        ("tilt bandwidth (-3 dB)", _g(d, "bandwidth_hz", ".3g", unit=" Hz") + _iv(d, "bandwidth_hz", ".3g", unit=" Hz")),
        ("fitted", "Bode fit, refined in the time domain (residual "
         f"{_g(d, 'time_domain_residual_deg', '.3g')} deg rms)" if d.get("time_domain_residual_deg") is not None
         else "Bode fit (frequency domain)"),
        ("dynamic acceleration", (f"accelerometer ~{100 * accel * 9.80665:.1f} cm from the pivot (r/g = {accel:.3g} s^2)"
         if accel > 0 else "not seen") + _iv(d, "lever_arm_m", ".1f", 100.0, " cm")),
        ("gyro lag", _g(d, "gyro_lag_s", ".1f", 1e3, " ms") + _iv(d, "gyro_lag_s", ".1f", 1e3, " ms")),
        ("gyro scale", _gyro_scale(d)),
        ("gyro bias", _g(d, "gyro_bias_dps", "+.3f", unit=" deg/s")),
        ("gyro saturation", _g(d, "gyro_saturation_fraction", ".2f", 100.0, " % of samples")),
        ("quality", _g(d, "quality", ".3f")),
    ]
    if d.get("delay_reference"):
        rows.insert(3, ("delay measured against", str(d["delay_reference"])))
    width = max(len(k) for k, _ in rows)
    lines = [f"{k:<{width}}  {v}" for k, v in rows]
    for w in d.get("warnings", []) or []:
        lines.append(f"warning: {w}")
    return "\n".join(lines)
