"""Benchmark: ``report.html``'s packed series -- size and time -- on 10 min and 1 h logs at 1 kHz.

    python benchmarks/bench_html.py [--minutes 10 60] [--tilt-rate 75]

Each log is :func:`bench_fuse.synthetic_log` (1 kHz, the tilt held at ``--tilt-rate`` Hz, or new every
sample with 0), analysed with every method; then :func:`tiltlog.render.html.log_series` packs it and
:func:`tiltlog.render.html.render_html` builds the page (figures left out: they add ~1-2 MB of PNG).
Printed: samples, the finest resolution kept, the packed series' MB, the page's MB, seconds to pack.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, nargs="+", default=[10.0, 60.0])
    ap.add_argument("--tilt-rate", type=float, default=75.0, help="tilt update rate, Hz (0: every sample)")
    args = ap.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_fuse import synthetic_log

    import tiltlog
    from tiltlog.render.html import log_series, render_html

    print(f"load: {os.getloadavg()[0]:.1f}")
    for minutes in args.minutes:
        log, _ = synthetic_log(60.0 * minutes, 1000.0, args.tilt_rate or None, seed=13)
        a = tiltlog.analyse(log)
        t = time.perf_counter()
        packed = log_series(a)
        t_pack = time.perf_counter() - t
        t = time.perf_counter()
        page = render_html("# tiltlog report\n\n## log\n\n### Figures\n", [{}], {}, [packed], ["log"])
        t_page = time.perf_counter() - t
        print(f"{minutes:g} min: {log.n_samples} samples, {len(packed.series)} series, bucket {packed.bucket} "
              f"({packed.resolution_words}); packed {packed.n_bytes / 1e6:.2f} MB, page {len(page) / 1e6:.2f} MB; "
              f"pack {t_pack:.2f} s, page {t_page:.2f} s")
    print(f"load: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
