"""``tiltlog export``: a params file's tuned filter as plain C99, the same arithmetic as ``fuse``.

:func:`export_filter` resolves the method through the one resolution
(:func:`tiltlog.resolve.resolve_filter`) -- with ``log``, exactly as ``fuse LOG --params`` does
(the log's rate, its gyro's rail, the choice on its encoder); without, the file as it is at the
file's rate or ``sample_rate_hz`` (``--rate``, the MCU loop's) -- picks the C blocks (input
corrections, then the filter core) and assembles ``PREFIX_filter.h`` and ``PREFIX_filter.c``
(``PREFIX`` default ``tiltlog``). The files hold no absolute path and no date: the same inputs give
the same bytes. The header is C++-safe (``extern "C"``).
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from tiltlog.errors import ParamsError
from tiltlog.export import filters_c as core, inputs_c as inputs
from tiltlog.export.cgen import Block, Field, c_real, render, render_const, state_bytes, to_float
from tiltlog.filters import REGISTRY, FilterParams, params_used
from tiltlog.filters.kalman import angle_bias_model
from tiltlog.filters.lagmodel import delay_in_samples, lag_state_model, window_length
from tiltlog.paramset import ParamSet
from tiltlog.resolve import ResolvedFilter, log_evidence, resolve_filter
from tiltlog.sysid.model import SensorModel

__all__ = ["ExportedFilter", "EXPORTABLE", "DEFAULT_PREFIX", "NO_RAIL_WARNING", "export_filter", "write_export"]

#: The methods the registry marks exportable (every method of ``fuse`` but the raw sensor).
EXPORTABLE: tuple[str, ...] = tuple(name for name, m in REGISTRY.items() if m.exportable)
#: The symbols' prefix without ``--prefix``: ``tiltlog_filter``, ``tiltlog_filter_step``, ...
DEFAULT_PREFIX = "tiltlog"
#: Said when the exported filter has no gyro rail (none in the file, none given, none in --log's log).
NO_RAIL_WARNING = ("no gyro rail in the params file nor --gyro-range: the C will not rebuild clipped peaks "
                   "(give the gyro's datasheet range with --gyro-range DPS)")
_PREFIX = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,30}")


@dataclass(frozen=True)
class ExportedFilter:
    """A generated filter: the two files' text and what they cost.

    Attributes
    ----------
    method : str
        The exported method.
    header, source : str
        ``tiltlog_filter.h`` and ``tiltlog_filter.c``.
    real : str
        ``"double"`` or ``"float"``.
    state_bytes : int
        ``sizeof(tiltlog_filter)`` (reals first, then 4-byte ints, padded).
    ops_per_step : int
        Floating-point operations per step (worst ordinary step; see ``ops_notes``).
    ops_notes : tuple of str
        Where they go, block by block.
    sample_rate_hz : float
        The rate the constants are baked for.
    params : FilterParams
        The resolved parameters.
    sensor : SensorModel or None
        The identified sensor (``model``).
    resolved : ResolvedFilter or None
        The one resolution it was built from (provenance of every value).
    prefix : str
        The symbols' prefix (``PREFIX_filter``, ``PREFIX_filter_step``, macros ``PREFIX_...``).
    warnings : tuple of str
        What the firmware engineer must know (no rail: clipped peaks are not rebuilt).
    """

    method: str
    header: str
    source: str
    real: str
    state_bytes: int
    ops_per_step: int
    ops_notes: tuple[str, ...]
    sample_rate_hz: float
    params: FilterParams
    sensor: SensorModel | None
    resolved: ResolvedFilter | None = None
    prefix: str = DEFAULT_PREFIX
    warnings: tuple[str, ...] = ()

    @property
    def file_names(self) -> tuple[str, str]:
        """``(PREFIX_filter.h, PREFIX_filter.c)``."""
        return f"{self.prefix}_filter.h", f"{self.prefix}_filter.c"


def _sources(resolved: ResolvedFilter) -> dict[str, str]:
    """Where each parameter came from, in words: ``(tuned: [paper] of params.toml)`` (every FilterParams field)."""
    out = {k: f"(default: tiltlog default at {resolved.sample_rate_hz:.9g} Hz)"
           for k in FilterParams.__dataclass_fields__}
    for k, o in resolved.origins.items():
        out[k] = f"({o.source}: {o.detail})"
    return out


def _core_blocks(method: str, p: FilterParams, sensor: SensorModel | None, dt: float, src: dict) -> list[Block]:
    kf_src = {"q_angle_deg2": f"q_angle_deg2, deg^2 per sample, {src['q_angle_deg2']}",
              "q_bias_dps2": f"q_bias_dps2, (deg/s)^2 per sample, {src['q_bias_dps2']}",
              "A1_deg2": f"A1_deg2, deg^2, {src['A1_deg2']}", "A2_deg2": f"A2_deg2, deg^2, {src['A2_deg2']}",
              "R": f"tilt measurement variance: A1_deg2, {src['A1_deg2']}",
              "P0": f"initial covariance: A1_deg2 on the angle, p0_bias_dps2 = {p.p0_bias_dps2!r} on the bias, "
                    f"{src['p0_bias_dps2']}"}
    F, Q, H = angle_bias_model(dt, p.q_angle_deg2, p.q_bias_dps2)
    G = np.array([dt, 0.0])
    P0 = np.diag([p.A1_deg2, p.p0_bias_dps2])
    x0 = [1.0, 0.0]
    N = p.delay_samples

    def kf(nh, title, every=False, nh_src=None):
        return core.horizon_block(F, G, Q, H, p.A1_deg2, P0, x0, nh, None, dt, title,
                                  {**kf_src, "NH": nh_src or f"horizon delay, samples: delay_samples {src['delay_samples']}"},
                                  every_sample=every)

    if method == "gyro":
        return [core.gyro_block()]
    if method == "cf":
        return [core.cf_block(p.beta_rad_s, dt, N, src, final=True)]
    if method == "kf":
        return [kf(0, "standard Kalman filter, delay ignored (ref_kf)", nh_src="no horizon: the delay is ignored")]
    if method == "horizon":
        return [kf(N, "delayed-horizon Kalman filter + output predictor (ref_horizon)")]
    if method in ("mkf", "paper"):
        blocks = [core.cf_block(p.beta_rad_s, dt, N, src, final=False)] if method == "paper" else []
        if N == 0:
            return blocks + [kf(0, "N = 0: the standard Kalman filter (ref_kf)", every=method == "paper",
                                nh_src="N = 0")]
        mk_src = {**kf_src, "N": f"delay N = update period, samples: delay_samples {src['delay_samples']}"}
        return blocks + [core.mkf_block(F, Q, p.A1_deg2, p.A2_deg2, P0, N, mk_src)]
    # model
    Nd = delay_in_samples(sensor, dt)
    nh_src = f"the sensor's pure delay {sensor.delay_s:.6g} s in samples {src['sensor']}"
    title = f"Kalman filter with the identified {sensor.kind} lag and delay (ref_model)"
    if sensor.kind in ("first_order", "second_order"):
        Fl, Gl, Ql, Hl = lag_state_model(sensor, dt, p.q_angle_deg2, p.q_bias_dps2)
        d = Fl.shape[0]
        v = np.zeros(d)
        v[0] = v[2] = 1.0
        P0l = p.A1_deg2 * np.outer(v, v)
        P0l[1, 1] = p.p0_bias_dps2
        return [core.horizon_block(Fl, Gl, Ql, Hl, p.A1_deg2, P0l, v, Nd, None, dt, title,
                                   {**kf_src, "P0": kf_src["P0"] + "; the lag states start on the angle", "NH": nh_src})]
    L = window_length(sensor, dt) if sensor.kind == "moving_average" else 1
    if L == 1:
        return [core.horizon_block(F, G, Q, H, p.A1_deg2, P0, x0, Nd, None, dt, title, {**kf_src, "NH": nh_src})]
    Hm = np.array([1.0, -dt * (L - 1) / 2.0])
    R = p.A1_deg2 + p.q_angle_deg2 * (L - 1) * (2 * L - 1) / (6.0 * L)
    return [core.horizon_block(F, G, Q, Hm, R, P0, x0, Nd + L - 1, L, dt, title,
                               {**kf_src, "R": f"A1_deg2 + q_angle (L-1)(2L-1)/(6L): the gyro noise inside the window, "
                                               f"{src['A1_deg2']}",
                                "NH": f"horizon N + L - 1: {nh_src} plus the window"})]


def export_filter(paramset: ParamSet, method: str | None = None, single: bool = False,
                  sample_rate_hz: float | None = None, *, log=None, gyro_range_dps: float | None = None,
                  prefix: str = DEFAULT_PREFIX) -> ExportedFilter:
    """Generate the C filter for ``method`` of ``paramset``.

    Parameters
    ----------
    paramset : ParamSet
        The params file (``identify -o`` / ``tune -o``).
    method : str or None
        Any method but ``tilt``; default the file's ``recommended`` (else ``paper``, as ``fuse``).
    single : bool
        ``float`` instead of ``double`` everywhere.
    sample_rate_hz : float or None
        ``--rate``: the base rate the firmware calls the filter at (the constants are computed for
        it); default the log's (``log``), else ``[identified] sample_rate_hz``.
    log : Log or None
        ``--log``: take this log's evidence exactly as ``fuse LOG --params`` does.
    gyro_range_dps : float or None
        ``--gyro-range``: the gyro's datasheet rail, deg/s (a flag: wins over the file and the log).
    prefix : str
        The symbols' prefix (two filters in one firmware: two prefixes).

    Raises
    ------
    ParamsError
        ``tilt``, an unknown method, ``model`` without an identification, no sample rate, a bad prefix.
    """
    if method is None:
        method = paramset.recommended or "paper"
    if method not in EXPORTABLE:
        raise ParamsError(f"cannot export {method!r}; choose from {', '.join(EXPORTABLE)}"
                          + (" (tilt is the raw sensor: nothing to run)" if method == "tilt" else ""))
    if not _PREFIX.fullmatch(prefix or ""):
        raise ParamsError(f"--prefix {prefix!r} is not a C identifier of 1-31 characters starting with a letter")
    if method == "model" and paramset.identified is None and log is None:
        raise ParamsError("method 'model' needs the [identified] table (run `tiltlog identify LOG -o params.toml`)")
    if gyro_range_dps is not None and not (gyro_range_dps > 0):
        raise ParamsError(f"--gyro-range must be a positive rate in deg/s, got {gyro_range_dps!r}")
    # no absolute path in the C: the file and the log by name only
    named = replace(paramset, source=os.path.basename(paramset.source) if paramset.source else "the params file")
    ev = log_evidence(log, named, sample_rate_hz=sample_rate_hz)
    resolved = resolve_filter(method, ev, named, {"gyro_range_dps": gyro_range_dps})
    rate = resolved.sample_rate_hz
    dt = 1.0 / rate
    p = resolved.params
    sensor = resolved.sensor if method == "model" else None
    src = _sources(resolved)
    warnings = () if math.isfinite(p.gyro_range_dps) else (NO_RAIL_WARNING,)
    blocks = [b for b in (inputs.clip_block(p.gyro_range_dps, dt, src["gyro_range_dps"], single),
                          inputs.gyro_lag_block(p.gyro_lag_s, dt, src["gyro_lag_s"])) if b is not None]
    b = inputs.gyro_scale_block(p.gyro_scale, src["gyro_scale"])
    blocks += [b] if b is not None else []
    if method == "model":
        b = inputs.dynamic_acceleration_block(sensor, dt)
        blocks += [b] if b is not None else []
    blocks += _core_blocks(method, p, sensor, dt, src)
    real = "float" if single else "double"
    fields = [f for b in blocks for f in b.fields if f.kind == "real"] + [f for b in blocks for f in b.fields if f.kind == "int"]
    fields.append(Field("int", "started", (), 1, "0 until the first sample"))
    nbytes = state_bytes(fields, 4 if single else 8)
    ops = sum(b.ops for b in blocks) + 2
    notes = tuple(b.ops_note or f"{b.name} ~{b.ops}" for b in blocks)
    log_name = os.path.basename(str(getattr(log, "source", "") or "")) if log is not None else ""
    header = _header(method, p, sensor, named, rate, real, blocks, fields, nbytes, ops, notes, src, resolved,
                     log_name, warnings)
    source = _source(blocks, fields)
    if single:
        header, source = to_float(header), to_float(source)
    header, source = _prefixed(render(header, real), prefix), _prefixed(render(source, real), prefix)
    return ExportedFilter(method, header, source, real, nbytes, ops, notes, rate, p, sensor, resolved, prefix,
                          warnings)


def _prefixed(text: str, prefix: str) -> str:
    """The symbols under ``prefix``: ``tiltlog_filter*`` -> ``PREFIX_filter*``, macros ``TL_`` / ``TILTLOG_`` ->
    ``PREFIX_`` (upper case; the default keeps ``TL_``)."""
    if prefix == DEFAULT_PREFIX:
        return text
    up = prefix.upper()
    text = re.sub(r"\btiltlog_filter", f"{prefix}_filter", text)
    text = re.sub(r"\bTILTLOG_", f"{up}_", text)
    return re.sub(r"\bTL_", f"{up}_", text)


def _comment_lines(method, p, sensor, paramset, rate, real, nbytes, ops, notes, src, resolved, log_name,
                   warnings) -> list[str]:
    path = paramset.source
    used = params_used(method)
    lines = [f"tiltlog export: method '{method}' ({real})",
             f"params file: {path}" + (f"; log: {log_name} (its evidence taken as `tiltlog fuse` takes it)"
                                       if log_name else ""),
             f"sample rate: {rate:.9g} Hz (Ts = {c_real(1.0 / rate)} s) {src['sample_rate_hz']} -- call "
             "tiltlog_filter_step once per sample at this rate",
             f"state: {nbytes} bytes (sizeof(tiltlog_filter)); about {ops} floating-point operations per step",
             *[f"  {n}" for n in notes], f"what runs: {resolved.ran.replace('_', ' ')} -- {resolved.reason}",
             "parameters (default / identified / tuned / log / flag: where each came from):"]
    for k in used:
        v = getattr(p, k)
        lines.append(f"  {k} = {v!r}  {src[k]}")
    if sensor is not None:
        lines.append(f"  sensor = {sensor.to_dict()}  {src['sensor']}")
    lines += [f"WARNING: {w}" for w in warnings]
    lines += ["initial state: the first call's tilt sample as the angle, zero bias (as fuse: nothing else is",
              "taken from the data); the first call also starts every input correction at rest."]
    how = f"LOG = {log_name}" if log_name else "a log without an encoder (with one, fuse weighs the file on it: export --log LOG)"
    lines += [f"Equal to `tiltlog fuse LOG --method {method} --params {path}` on the same samples, {how}",
              "(the tests check 1e-9 deg in double; see the README for float)."]
    return lines


def _header(method, p, sensor, paramset, rate, real, blocks, fields, nbytes, ops, notes, src, resolved, log_name,
            warnings) -> str:
    com = "\n".join((" * " + ln).rstrip() for ln in _comment_lines(method, p, sensor, paramset, rate, real, nbytes, ops,
                                                                   notes, src, resolved, log_name, warnings))
    defines = [("TL_SAMPLE_RATE_HZ", c_real(rate), "the base rate the constants are baked for, Hz"),
               ("TL_DT_S", c_real(1.0 / rate), "sample period, s")]
    defines += [(n, str(v), c) for b in blocks for (n, v, c) in b.defines]
    dtext = "\n".join(f"#define {n} {v}  /* {c} */" for n, v, c in defines)
    ftext = "\n".join(f"    {'$T' if fl.kind == 'real' else 'int'} {fl.name}{''.join(f'[{d}]' for d in fl.dims)};"
                      + (f"  /* {fl.comment} */" if fl.comment else "") for fl in fields)
    return f"""/* tiltlog_filter.h -- generated by `tiltlog export`; do not edit (re-export instead).
{com}
 */
#ifndef TILTLOG_FILTER_H
#define TILTLOG_FILTER_H

#ifdef __cplusplus
extern "C" {{
#endif

#define TILTLOG_METHOD "{method}"
{dtext}

/* The whole filter state: allocate it anywhere (stack, static), no heap. */
typedef struct tiltlog_filter {{
{ftext}
}} tiltlog_filter;

/* Reset to the start of a run (the first step then takes its initial angle from the tilt). */
void tiltlog_filter_init(tiltlog_filter *f);

/* One base-rate sample: gyro in deg/s, tilt in deg, tilt_new = 1 when the tilt sample is fresh.
 * Returns the angle estimate for this sample, deg. */
$T tiltlog_filter_step(tiltlog_filter *f, $T gyro_dps, $T tilt_deg, int tilt_new);

#ifdef __cplusplus
}}
#endif

#endif /* TILTLOG_FILTER_H */
"""


def _zero(fl) -> str:
    if not fl.dims:
        return f"    f->{fl.name} = 0;\n"
    idx = "ijk"[: len(fl.dims)]
    loops = "".join(f"for ({v} = 0; {v} < {d}; ++{v}) " for v, d in zip(idx, fl.dims))
    return f"    {loops}f->{fl.name}{''.join(f'[{v}]' for v in idx)} = 0;\n"


def _source(blocks, fields) -> str:
    need_math = any(b.math for b in blocks)
    consts = "\n".join(render_const(c) for b in blocks for c in b.consts)
    helpers = "".join(b.helpers for b in blocks)
    zero = "".join(_zero(fl) for fl in fields)
    init = "".join(b.init for b in blocks)
    inc = "#include <math.h>\n" if need_math else ""
    return f"""/* tiltlog_filter.c -- generated by `tiltlog export`; see tiltlog_filter.h for where every constant came from. */
{inc}#include "tiltlog_filter.h"

{consts}
{helpers}
void tiltlog_filter_init(tiltlog_filter *f)
{{
    int i, j;
    (void)i; (void)j;
{zero}{init}}}

$T tiltlog_filter_step(tiltlog_filter *f, $T gyro_dps, $T tilt_deg, int tilt_new)
{{
    int first = !f->started;
    $T rate = gyro_dps, corr = 0.0, u, y = tilt_deg, out = 0.0;
    (void)tilt_new;
{_inputs_then_core(blocks)}
    f->started = 1;
    return out;
}}
"""


def _inputs_then_core(blocks) -> str:
    pre = [b for b in blocks if b.name in ("clip", "gyro_lag")]
    post = [b for b in blocks if b.name not in ("clip", "gyro_lag")]   # gyro_scale first: it divides u and rate
    return "".join(b.step for b in pre) + "    u = rate + corr;\n" + "".join(b.step for b in post)


def write_export(exported: ExportedFilter, out_dir: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``PREFIX_filter.h`` and ``PREFIX_filter.c`` into ``out_dir`` (created), atomically.

    A failure (a full disk) leaves no directory this call created and no half-written file.
    """
    from tiltlog.io.atomic import atomic_write, made_dirs

    d = Path(out_dir)
    if d.exists() and not d.is_dir():
        raise ParamsError(f"{d}: not a directory")
    paths = tuple(d / name for name in exported.file_names)
    with made_dirs(d):
        for path, text in zip(paths, (exported.header, exported.source)):
            with atomic_write(path, "w") as f:
                f.write(text)
    return paths
