"""What the causal alignment costs (issue 21 item 5): every method's error against the hidden truth.

    PYTHONPATH=. python studies/causal_alignment.py [--seeds 2] [--duration 30] [--sensor identified|true]
                                                    [--json out.json]
    PYTHONPATH=. python studies/causal_alignment.py --compare BEFORE.json AFTER.json

Run it once on this tree and once on a tree from before the change (its alignment: a uniform
grid at the gyro's rate, the gyro *linearly interpolated* onto it -- up to one gyro sample from
the future -- the tilt held); ``--compare A.json B.json`` prints the table of both. Each case is a
``tiltlog simulate`` rig (profile swing / fast / one-direction, base rate 50 / 100 / 200 / 500 Hz,
every channel's sample times jittered by 10 % of the gyro's period, each at its own rate: tilt
polled at 0.9 x the base rate, encoder at 1.1 x). Every method runs with
``default_params(log, sensor)`` -- ``--sensor true``: the rig's true sensor model, so the table
shows the alignment alone; ``--sensor identified`` (default): the log's identification, end to
end (an identified delay that moves by one sample moves mkf / horizon by 10-50 % either way) --
and its RMS error after 2 s is taken against the simulator's true angle at each grid sample's own
source time (``Log.t_ns``; the old tree's ``t0_ns + t_s``), from its 2.4 kHz motion, not the
logged truth channel.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys

import numpy as np

from tiltlog.filters import REGISTRY, default_params, run_method
from tiltlog.paramset import Identified
from tiltlog.simulate import RigConfig, simulate
from tiltlog.sysid.identify import identify

PROFILES = ("swing", "fast", "one-direction")
RATES_HZ = (50.0, 100.0, 200.0, 500.0)
SKIP_S = 2.0


def grid_times_s(log) -> np.ndarray:
    """Each grid sample's time on the simulator's clock (both alignments)."""
    if hasattr(log, "t_ns"):
        return np.asarray(log.t_ns, dtype=np.float64) / 1e9
    return log.t0_ns / 1e9 + log.t_s


def case(profile: str, rate_hz: float, seed: int, duration_s: float, true_sensor: bool = False) -> dict:
    rec = simulate(RigConfig(profile=profile, duration_s=duration_s, seed=seed, gyro_rate_hz=rate_hz,
                             tilt_poll_rate_hz=0.9 * rate_hz, encoder_rate_hz=1.1 * rate_hz,
                             truth_rate_hz=rate_hz, jitter_s=0.1 / rate_hz))
    log = rec.to_log()
    sensor = rec.sensor_model() if true_sensor else Identified.from_identification(identify(log)).sensor
    params = default_params(log, sensor)
    truth = np.interp(grid_times_s(log), rec.motion.t_s, rec.motion.theta_deg)
    k0 = int(round(SKIP_S * log.sample_rate_hz))
    rms = {}
    for name in REGISTRY:
        est = run_method(name, log, params, sensor)
        rms[name] = float(np.sqrt(np.mean((est.theta_deg[k0:] - truth[k0:]) ** 2)))
    return {"profile": profile, "rate_hz": rate_hz, "seed": seed, "delay_samples": params.delay_samples,
            "rms_deg": rms}


def compare(before_path: str, after_path: str) -> str:
    before, after = json.load(open(before_path)), json.load(open(after_path))
    key = lambda c: (c["profile"], c["rate_hz"], c["seed"])  # noqa: E731
    b = {key(c): c for c in before}
    lines = [("| base rate | method | median RMS before (interpolated gyro) | median RMS after (causal) | "
              "median after / before | worst after / before |"), "|---|---|---|---|---|---|"]
    for rate in RATES_HZ:
        cases = [c for c in after if c["rate_hz"] == rate and key(c) in b]
        for name in cases[0]["rms_deg"]:
            x = [b[key(c)]["rms_deg"][name] for c in cases]
            y = [c["rms_deg"][name] for c in cases]
            r = [yi / xi for xi, yi in zip(x, y)]
            lines.append(f"| {rate:g} Hz | {name} | {statistics.median(x):.4f} | {statistics.median(y):.4f} | "
                         f"{statistics.median(r):.3f} | {max(r):.3f} |")
    lines += ["", "Pooled over the fused methods with the delay (mkf, paper, horizon, model) and every case:", "",
              "| base rate | pairs | geometric mean after / before (95 % interval) | mean RMS change, deg |",
              "|---|---|---|---|"]
    for rate in RATES_HZ:
        lr, d = [], []
        for c in after:
            if c["rate_hz"] == rate and key(c) in b:
                for name in ("mkf", "paper", "horizon", "model"):
                    x, y = b[key(c)]["rms_deg"][name], c["rms_deg"][name]
                    lr.append(math.log(y / x))
                    d.append(y - x)
        g, se = statistics.mean(lr), statistics.stdev(lr) / math.sqrt(len(lr))
        lines.append(f"| {rate:g} Hz | {len(lr)} | {math.exp(g):.4f} ({math.exp(g - 1.96 * se):.4f} .. "
                     f"{math.exp(g + 1.96 * se):.4f}) | {statistics.mean(d):+.4f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--json", default=None)
    ap.add_argument("--sensor", choices=("identified", "true"), default="identified")
    ap.add_argument("--compare", nargs=2, metavar=("BEFORE", "AFTER"))
    a = ap.parse_args(argv)
    if a.compare:
        print(compare(*a.compare))
        return 0
    out = [case(p, r, s, a.duration, a.sensor == "true") for r in RATES_HZ for p in PROFILES for s in range(1, a.seeds + 1)]
    text = json.dumps(out, indent=1)
    if a.json:
        open(a.json, "w").write(text)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
