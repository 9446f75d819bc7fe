"""Which of the independent rig's physics costs ``model`` most: each flaw switched off in turn.

    python studies/indep_ablation.py [--rigs R1,R5] [--motions swing,mixed]

For each rig and motion of ``studies/indep_rig.py`` (the seeds of ``studies/heldout.py``, so the
"as is" rows are the logs of its tables), the untuned ``model`` with the data-driven starting values
(``model0``) and the paper's pipeline with default parameters, on the log as is, with the gyro scale
error removed (``gyro_scale = 1``), with the accelerometer at the pivot (``lever_arm_m = 0``: no
tangential, no centripetal acceleration), and with both.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import heldout  # noqa: E402
import indep_rig  # noqa: E402

VARIANTS = {"as is": {}, "gyro scale 1": dict(gyro_scale=1.0), "lever arm 0": dict(lever_arm_m=0.0),
            "both": dict(gyro_scale=1.0, lever_arm_m=0.0)}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rigs", default="R1,R5", help="rig labels, comma-separated")
    ap.add_argument("--motions", default="swing,mixed", help="motions, comma-separated")
    args = ap.parse_args(argv)
    labels, motions = args.rigs.split(","), args.motions.split(",")
    print("| rig | motion | variant | model0 | paper default |\n|---|---|---|---:|---:|")
    with tempfile.TemporaryDirectory(prefix="ablation-") as tmp:
        for i, rig in enumerate(indep_rig.RIGS):
            if rig.name.split()[0] not in labels:
                continue
            for k, m in enumerate(indep_rig.MOTIONS):
                if m not in motions:
                    continue
                for label, kw in VARIANTS.items():
                    path = Path(tmp) / "log.csv"
                    indep_rig.write_csv(path, indep_rig.record(replace(rig, **kw), m, 60.0, 1000 + 100 * i + k))
                    b = heldout.baselines(heldout._load(path))
                    print(f"| {rig.name.split()[0]} | {m} | {label} | {b.model0_deg:.3f} | {b.paper_deg:.3f} |")


if __name__ == "__main__":
    main()
