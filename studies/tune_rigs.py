"""Accuracy study for issue 6: tune on one log of a rig, measure on other logs of the same rig.

    python studies/tune_rigs.py [--duration 60] [--json]

For each simulated rig (varied delays, sensor filters, rates, noise, and real-world flaws), a
``swing`` log (seed 1) is tuned and two held-out logs of the same rig are measured: another swing
(seed 2) and a ``one-direction`` run (seed 3). Printed per rig: the held-out RMS of ``paper`` with
the paper's default parameters, of the recommended method, their ratio (target <= 0.5), ``model``
tuned vs ``paper`` tuned, and the raw tilt / integrated gyro (the recommended method must never be
worse than the better of the two).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from tiltlog.filters import default_params, run_method
from tiltlog.log import RawChannel
from tiltlog.metrics import error_metrics, evaluation_window
from tiltlog.paramset import Identified
from tiltlog.simulate import RigConfig, simulate
from tiltlog.sysid.identify import identify
from tiltlog.tune import tune

RIGS = {
    "default (MA 0.6 s, 0.2 s, 100 Hz)": {},
    "1st order 0.16 Hz, 0.1 s, 100 Hz": dict(tilt_filter="first_order", tilt_bandwidth_hz=0.16, tilt_delay_s=0.1),
    "2nd order 0.3 Hz, 0.3 s, 200 Hz": dict(tilt_filter="second_order", tilt_bandwidth_hz=0.3, tilt_delay_s=0.3,
                                             gyro_rate_hz=200.0, encoder_rate_hz=200.0, truth_rate_hz=200.0),
    "MA 0.3 s, 0.05 s, tilt 50 Hz, 200 Hz": dict(tilt_window_s=0.3, tilt_delay_s=0.05, tilt_rate_hz=50.0,
                                                 gyro_rate_hz=200.0, encoder_rate_hz=200.0, truth_rate_hz=200.0),
    "1st order 0.5 Hz, 0.4 s, noisy": dict(tilt_filter="first_order", tilt_bandwidth_hz=0.5, tilt_delay_s=0.4,
                                           tilt_noise_deg=0.3, gyro_noise_dps=0.4),
    "no lag, pure delay 0.25 s, tilt 20 Hz": dict(tilt_filter="none", tilt_delay_s=0.25, tilt_rate_hz=20.0),
    "MA 1.0 s, 0.1 s, lever arm 0.2 m, 1 kHz": dict(tilt_window_s=1.0, tilt_delay_s=0.1, lever_arm_m=0.2,
                                                   gyro_rate_hz=1000.0, encoder_rate_hz=1000.0, truth_rate_hz=1000.0,
                                                   sim_rate_hz=4000.0),
    "flaw: jittered timestamps (2 ms)": dict(jitter_s=0.002),
    "flaw: held gyro samples (every 2nd)": dict(_hold_gyro=2),
    "flaw: gyro saturation (range 40 deg/s)": dict(gyro_range_dps=40.0),
    "flaw: gyro saturation (range 30 deg/s)": dict(gyro_range_dps=30.0),
}


def make_log(profile: str, seed: int, duration_s: float, opts: dict):
    opts = dict(opts)
    hold = opts.pop("_hold_gyro", 0)
    rec = simulate(RigConfig(profile=profile, duration_s=duration_s, seed=seed, **opts))
    ch = dict(rec.channels)
    if hold:
        g = ch["gyro"]
        v = g.values.copy()
        v = v[(np.arange(v.size) // hold) * hold]  # the logger repeated the gyro sample
        ch["gyro"] = RawChannel("gyro", g.t_s, v, g.source, g.unit)
    from tiltlog.io.align import align_channels

    return align_channels(ch, source=f"{profile}/{seed}")


def rms(method, log, params, ident):
    w = evaluation_window(log.n_samples, log.sample_rate_hz, 2.0)
    return error_metrics(run_method(method, log, params, ident.sensor).theta_deg, log.encoder_deg, w).rms_deg


def study(duration_s: float, only: str = "") -> list[dict]:
    rows = []
    for name, opts in RIGS.items():
        if only and only not in name:
            continue
        tune_log = make_log("swing", 1, duration_s, opts)
        held = [make_log("swing", 2, duration_s, opts), make_log("one-direction", 3, duration_s, opts)]
        ident = Identified.from_identification(identify(tune_log))
        res = tune(tune_log, ident, validate=held)
        rec = res.recommended
        pd_held = float(np.mean(res.paper_default_held_out_deg))
        rec_held = res.methods[rec].held_out_mean_deg
        raw = {m: float(np.mean([rms(m, lg, default_params(lg, ident.sensor), ident) for lg in held]))
               for m in ("tilt", "gyro")}
        rows.append({
            "rig": name,
            "identified": ident.sensor.to_dict(),
            "recommended": rec,
            "paper_default_held_out_deg": pd_held,
            "recommended_held_out_deg": rec_held,
            "ratio": rec_held / pd_held,
            "model_tuned_held_out_deg": res.methods["model"].held_out_mean_deg,
            "paper_tuned_held_out_deg": res.methods["paper"].held_out_mean_deg,
            "tilt_held_out_deg": raw["tilt"],
            "gyro_held_out_deg": raw["gyro"],
        })
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--only", default="", help="run only the rigs whose name contains this text")
    args = ap.parse_args()
    rows = study(args.duration, args.only)
    if args.json:
        print(json.dumps(rows, indent=1))
        return
    print("| rig | recommended | paper default | recommended | ratio | paper tuned | model tuned | tilt | gyro |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['rig']} | {r['recommended']} | {r['paper_default_held_out_deg']:.3f} | "
              f"{r['recommended_held_out_deg']:.3f} | {r['ratio']:.2f} | {r['paper_tuned_held_out_deg']:.3f} | "
              f"{r['model_tuned_held_out_deg']:.3f} | {r['tilt_held_out_deg']:.2f} | {r['gyro_held_out_deg']:.2f} |")
    print("\nheld-out RMS against the encoder in degrees, mean of a swing and a one-direction log of the same rig")


if __name__ == "__main__":
    main()
