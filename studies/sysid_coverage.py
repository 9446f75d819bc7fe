"""Coverage study (issue 10): do identify's 90 % intervals cover the truth on 20 s logs of first-order rigs?

    python studies/sysid_coverage.py [--cases 48] [--duration 20] [-o studies/SYSID_COVERAGE.md]

Each case is a rig of ``tiltlog simulate`` (its CMPS10-like physics, not the model the fit uses:
the first-order filter runs as a bilinear IIR at the sensor's own 75 Hz clock, the accelerometer
reads atan2 of gravity plus tangential *and centripetal* acceleration, 0.1 deg quantisation, a
held 75 Hz output, an MLX90609-like gyro with a 16 Hz discrete low-pass, bias random walk and a
10-bit ADC) with seeded random parameters: bandwidth 0.15-1 Hz, pure delay 0.05-0.4 s, base
rate 100 or 200 Hz, lever arm 0-10 cm, profile swing / fast / one-direction in turn, and on every
second case a gyro scale error of 0.88-0.95 (the recorded gyro multiplied by it). Truth: the
rig's ``sensor_model()`` (pure delay includes the 75 Hz hold's half period), the gyro low-pass's
time constant, the scale.

For each figure the table gives how often its interval covers the truth, the median interval
width, and the accuracy targets (pure delay within 2 samples, bandwidth within 15 %).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from tiltlog.io.align import align_channels
from tiltlog.log import RawChannel
from tiltlog.simulate import RigConfig, simulate
from tiltlog.sysid.identify import identify

PROFILES = ("swing", "fast", "one-direction")
FIGURES = ("delay_s", "tau_s", "bandwidth_hz", "group_delay_s", "lever_arm_m", "gyro_lag_s", "gyro_scale")


def make_case(i: int, duration_s: float):
    rng = np.random.default_rng(10_000 + i)
    bw = float(rng.uniform(0.15, 1.0))
    delay = float(rng.uniform(0.05, 0.4))
    rate = float(rng.choice([100.0, 200.0]))
    arm = float(rng.uniform(0.0, 0.1))
    scale = float(rng.uniform(0.88, 0.95)) if i % 2 else 1.0
    cfg = RigConfig(profile=PROFILES[i % 3], duration_s=duration_s, seed=i, tilt_filter="first_order",
                    tilt_bandwidth_hz=bw, tilt_delay_s=delay, gyro_rate_hz=rate, encoder_rate_hz=rate,
                    truth_rate_hz=rate, lever_arm_m=arm)
    ch = dict(simulate(cfg).channels)
    g = ch["gyro"]
    ch["gyro"] = RawChannel("gyro", g.t_s, g.values * scale, g.source, g.unit)
    log = align_channels(ch, source=f"case {i}")
    a = math.exp(-2 * math.pi * cfg.gyro_bandwidth_hz / cfg.sim_rate_hz)
    m = cfg.sensor_model()
    truth = {"delay_s": m.delay_s, "tau_s": m.tau_s, "bandwidth_hz": m.bandwidth_hz,
             "group_delay_s": m.group_delay_s, "lever_arm_m": arm,
             "gyro_lag_s": a / (1 - a) / cfg.sim_rate_hz, "gyro_scale": scale}
    return cfg, log, truth


def run(n_cases: int, duration_s: float, only: list[int] | None = None) -> list[dict]:
    rows = []
    for i in (range(n_cases) if not only else only):
        cfg, log, truth = make_case(i, duration_s)
        t0 = time.perf_counter()
        try:
            ident = identify(log)
        except Exception as exc:  # a refusal is a result of the study, not a crash of it
            rows.append({"case": i, "cfg": cfg, "truth": truth, "error": str(exc)})
            continue
        iv = ident.intervals
        got = {"delay_s": ident.delay_s, "tau_s": ident.model.tau_s, "bandwidth_hz": ident.bandwidth_hz,
               "group_delay_s": ident.group_delay_s, "lever_arm_m": ident.model.lever_arm_m,
               "gyro_lag_s": ident.gyro_lag_s,
               "gyro_scale": math.nan if ident.gyro_scale is None else ident.gyro_scale.scale}
        rows.append({"case": i, "cfg": cfg, "truth": truth, "got": got, "iv": iv, "kind": ident.model.kind,
                     "seconds": time.perf_counter() - t0, "rate": log.sample_rate_hz,
                     "warned": any("cannot be told apart" in w for w in ident.warnings),
                     "band": ident.excited_band_hz})
        print(f"case {i:2d} {cfg.profile:13s} bw {truth['bandwidth_hz']:.2f} d {truth['delay_s']:.3f} -> "
              f"{ident.model.kind:14s} d {ident.delay_s:.3f} {iv.get('delay_s')} bw {ident.bandwidth_hz:.3f} "
              f"{iv.get('bandwidth_hz')} ({rows[-1]['seconds']:.2f} s)", file=sys.stderr, flush=True)
    return rows


def _fmt_iv(r):
    return "-" if r is None else f"{r[0]:.4g}-{r[1]:.4g}"


def table(rows: list[dict], duration_s: float) -> str:
    ok = [r for r in rows if "got" in r]
    lines = [f"# Identification coverage on {duration_s:g} s logs of first-order rigs (issue 10)", "",
             (f"`python studies/sysid_coverage.py --cases {len(rows)} --duration {duration_s:g}` "
              f"(seeded; {len(rows)} cases, {len(rows) - len(ok)} refused). See the script's docstring for the rigs."),
             "", "| figure | intervals covering the truth | coverage | median 90 % width | cases with an interval |",
             "|---|---:|---:|---:|---:|"]
    for name in FIGURES:
        have = [r for r in ok if r["iv"].get(name) is not None and math.isfinite(r["truth"][name])]
        cover = [r for r in have if r["iv"][name][0] <= r["truth"][name] <= r["iv"][name][1]]
        widths = [r["iv"][name][1] - r["iv"][name][0] for r in have]
        cov = f"{100 * len(cover) / len(have):.0f} %" if have else "-"
        med = f"{statistics.median(widths):.4g}" if widths else "-"
        lines.append(f"| {name} | {len(cover)} / {len(have)} | {cov} | {med} | {len(have)} / {len(ok)} |")
    d_ok = [r for r in ok if abs(r["got"]["delay_s"] - r["truth"]["delay_s"]) * r["rate"] <= 2.0]
    b_ok = [r for r in ok if abs(r["got"]["bandwidth_hz"] / r["truth"]["bandwidth_hz"] - 1) <= 0.15]
    fo = [r for r in ok if r["kind"] == "first_order"]
    warned = [r for r in ok if r["warned"]]
    late = [r for r in ok if r["case"] >= 12]
    cells = []
    for name in ("delay_s", "bandwidth_hz", "group_delay_s", "gyro_scale"):
        have = [r for r in late if r["iv"].get(name) is not None]
        cover = [r for r in have if r["iv"][name][0] <= r["truth"][name] <= r["iv"][name][1]]
        cells.append(f"{name} {len(cover)} / {len(have)}")
    lines += ["", f"The model-error floors of the intervals were set on cases 0-11; on cases 12-{len(rows) - 1} alone: "
              + ", ".join(cells) + "."]
    n_all = len(rows)
    lines += ["", "Targets over the identified cases, and over all cases with a refusal counted as a miss:", "",
              "| target | of the identified | of all cases (refused = missed) |", "|---|---:|---:|",
              f"| pure delay within 2 samples | {len(d_ok)} / {len(ok)} | {len(d_ok)} / {n_all} |",
              f"| bandwidth within 15 % | {len(b_ok)} / {len(ok)} | {len(b_ok)} / {n_all} |",
              f"| family first order (the truth) | {len(fo)} / {len(ok)} | {len(fo)} / {n_all} |",
              f"| 'cannot be told apart' warning | {len(warned)} / {len(ok)} | - |",
              f"| refused (too little band) | - | {n_all - len(ok)} / {n_all} |",
              f"| median identify time | {statistics.median(r['seconds'] for r in ok):.2f} s | - |",
              "", "Cases outside an interval or a target:", "",
              "| case | profile | truth: delay, bandwidth, scale | found: family, delay [90 %], bandwidth [90 %], scale [90 %] |",
              "|---|---|---|---|"]
    for r in rows:
        if "got" not in r:
            lines.append(f"| {r['case']} | {r['cfg'].profile} | refused | {r['error']} |")
            continue
        t, g, iv = r["truth"], r["got"], r["iv"]
        miss = [n for n in ("delay_s", "bandwidth_hz", "gyro_scale") if not (iv.get(n) and iv[n][0] <= t[n] <= iv[n][1])]
        off = r not in d_ok or r not in b_ok
        if miss or off:
            lines.append(f"| {r['case']} | {r['cfg'].profile} | {t['delay_s']:.3f} s, {t['bandwidth_hz']:.3f} Hz, "
                         f"{t['gyro_scale']:.3f} | {r['kind']}, {g['delay_s']:.3f} [{_fmt_iv(iv.get('delay_s'))}], "
                         f"{g['bandwidth_hz']:.3f} [{_fmt_iv(iv.get('bandwidth_hz'))}], {g['gyro_scale']:.3f} "
                         f"[{_fmt_iv(iv.get('gyro_scale'))}]; outside: {', '.join(miss) or '-'} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=48)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("-o", "--output", default=None)
    ap.add_argument("--only", type=int, nargs="+", default=None, help="run only these case numbers (a quick look)")
    args = ap.parse_args()
    text = table(run(args.cases, args.duration, args.only), args.duration)
    if args.output:
        from tiltlog.io.atomic import atomic_write

        with atomic_write(Path(args.output)) as fh:
            fh.write(text)
    print(text)


if __name__ == "__main__":
    main()
