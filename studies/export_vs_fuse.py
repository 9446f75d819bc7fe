"""The firmware against the replay (issue 21 item 3): max |C - fuse| per method, with and without ``export --log``.

    python studies/export_vs_fuse.py [--md FILE]

A rig identified on a calm swing (the gyro never clips: no rail in the file) and replayed on (a) a fast run of the
same rig whose gyro clips at 40 deg/s and (b) a jittered-clock swing at 100.001 Hz. Per method: the C compiled in
double and float from ``export --log LOG`` (the one resolution, LOG's evidence as ``fuse`` takes it) and from
``export`` alone (the file as it is, at the file's rate), each replayed on ``fuse LOG --params --inputs``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
from click.testing import CliRunner

from tiltlog.cli import cli
from tiltlog.export import EXPORTABLE

ROOT = Path(__file__).resolve().parents[1]
REPLAY = ROOT / "tests" / "c" / "replay.c"


def invoke(*args):
    res = CliRunner().invoke(cli, [str(a) for a in args])
    if res.exit_code != 0:
        raise SystemExit(f"tiltlog {' '.join(map(str, args))}: {res.output}")
    return res


def c_max(params, log, method, est, d, extra, single):
    invoke("export", "--params", params, "--method", method, "-o", d, *extra, *(["--float"] if single else []))
    exe = d / "replay"
    real = "float" if single else "double"
    subprocess.run(["cc", "-std=c99", "-O2", f"-DREAL={real}", "-I", str(d), str(d / "tiltlog_filter.c"), str(REPLAY),
                    "-o", str(exe), "-lm"], check=True)
    df = pd.read_csv(est)
    text = "\n".join(f"{g!r} {t!r} {int(n)}" for g, t, n in zip(df.gyro_dps.tolist(), df.tilt_deg.tolist(), df.tilt_new))
    out = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True).stdout
    theta = np.array(out.split(), dtype=float)[1:]
    return float(np.max(np.abs(theta - df.theta_deg.to_numpy())))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--md", type=Path)
    a = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        calm, clip, jit, params = d / "calm.csv", d / "clip.csv", d / "jitter.csv", d / "calm.toml"
        invoke("simulate", "swing", "-o", calm, "--duration-s", "30", "--seed", "1")
        invoke("simulate", "fast", "-o", clip, "--duration-s", "30", "--seed", "2", "--gyro-range-dps", "40")
        invoke("simulate", "swing", "-o", jit, "--duration-s", "30", "--seed", "3", "--gyro-rate-hz", "100.001",
               "--encoder-rate-hz", "100.001", "--truth-rate-hz", "100.001", "--jitter-s", "0.0005")
        invoke("identify", calm, "-o", params)
        for name, log in (("clips at 40 deg/s (tuning log did not)", clip), ("jittered clock, 100.001 Hz", jit)):
            for method in EXPORTABLE:
                est = d / f"{method}.csv"
                invoke("fuse", log, "--params", params, "--method", method, "-o", est, "--inputs")
                k = len(rows)
                row = {"log": name, "method": method}
                for key, extra, single in (("log_double", ["--log", log], False), ("log_float", ["--log", log], True),
                                           ("file_double", [], False)):
                    w = d / f"c{k}_{key}"
                    row[key] = c_max(params, log, method, est, w, extra, single)
                rows.append(row)
                print(row, file=sys.stderr)
    lines = ["| log | method | export --log, double | export --log, float | export (file as is), double |",
             "|---|---|---:|---:|---:|"]
    lines += [f"| {r['log']} | {r['method']} | {r['log_double']:.2g} | {r['log_float']:.2g} | {r['file_double']:.3g} |"
              for r in rows]
    text = "max |C - fuse| in deg over the log\n\n" + "\n".join(lines) + "\n"
    if a.md:
        a.md.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
