"""Family confusion (issue 10): which lag family identify calls first-order sensors of seeded rigs.

    python studies/sysid_families.py CASES DURATIONS      e.g.  python studies/sysid_families.py 18 30,60

Rigs of ``tiltlog simulate`` (CMPS10-like physics): first order, bandwidth 0.2-1 Hz, pure delay
0.05-0.35 s, 100 or 200 Hz, profiles one-direction / swing / fast in turn, the durations in turn.
Prints one line per log and the count of each family found ("refused": identify raised). The
"before" numbers of the report are this script run on the parent commit (in-sample choice,
30 s minimum).
"""
import sys

import numpy as np

from tiltlog.io.align import align_channels
from tiltlog.simulate import simulate
from tiltlog.simulate.config import RigConfig
from tiltlog.sysid.identify import identify


def main() -> None:
    n = int(sys.argv[1])
    durs = [float(x) for x in sys.argv[2].split(",")]
    conf = {}
    for i in range(n):
        rng = np.random.default_rng(4000 + i)
        bw = float(rng.uniform(0.2, 1.0))
        d = float(rng.uniform(0.05, 0.35))
        prof = ["one-direction", "swing", "fast"][i % 3]
        dur = durs[i % len(durs)]
        o = dict(tilt_filter="first_order", tilt_delay_s=d, tilt_bandwidth_hz=bw, gyro_rate_hz=float(rng.choice([100.0, 200.0])))
        cfg = RigConfig(profile=prof, duration_s=dur, seed=i, **o)
        log = align_channels(dict(simulate(cfg).channels))
        tm = cfg.sensor_model()
        try:
            idn = identify(log)
            k = idn.model.kind
            err = f"d {1e3*(idn.delay_s-tm.delay_s):+.0f} ms bw {100*(idn.bandwidth_hz/tm.bandwidth_hz-1):+.0f} %"
        except Exception as e:
            k = "refused"
            err = str(e)[:60]
        conf[k] = conf.get(k, 0) + 1
        print(f"{i:2d} {prof[:5]} {dur:.0f}s bw={bw:.2f} d={d:.2f} -> {k} {err}", flush=True)
    print(n, "first-order logs:", conf)


if __name__ == "__main__":
    main()
