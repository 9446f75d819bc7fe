"""Are the 20 s identification misses fit failures or what the log supports? (issue 10, ``SYSID_COVERAGE.md``)

    python studies/sysid_misses.py [--cases 60] [--duration 20]

For every case of ``sysid_coverage.py`` (same seeds) whose pure delay misses the truth by more
than 2 samples, a profile of the held-out error: the true family is fitted again with the pure
delay **pinned at the truth** (its lag and lever-arm term free), by the same blocked
cross-validation that chose the family (:func:`tiltlog.sysid.holdout.choose_by_holdout`: refitted
without each of the five blocks, scored on the block left out). Its held-out error is compared with
the chosen model's. When the pinned truth predicts the left-out blocks no better than the model
found (ratio >= 1) -- and so does the best of the first- and second-order families with that pure
delay (the last column) -- no estimator that judges by prediction can get nearer the truth from
this log: the split is not in the data. A ratio well below 1 would be a fit failure.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sysid_coverage import make_case  # noqa: E402

import tiltlog.sysid.output_error as oe  # noqa: E402
from tiltlog.errors import NotIdentifiable  # noqa: E402
from tiltlog.sysid.holdout import choose_by_holdout, fold_masks  # noqa: E402
from tiltlog.sysid.identify import identify  # noqa: E402


def pinned_held_out_sse(kind: str, true_model, fit, stretches) -> float:
    """The held-out error of family ``kind`` with its pure delay fixed at ``true_model``'s."""
    d = float(true_model.delay_s)
    keys = oe._keys(kind)
    x0 = [d if k == "delay_s" else getattr(true_model, k, None) if getattr(true_model, k, None) is not None
          else getattr(fit.model, k, 0.5) for k in keys]
    saved = oe.BOUNDS["delay_s"]
    oe.BOUNDS["delay_s"] = (d - 1e-9, d + 1e-9)
    try:
        full = oe.refine_params(kind, np.asarray(x0, dtype=float), stretches)
        ho = choose_by_holdout({kind: full}, stretches, fold_masks(stretches), kind)
    finally:
        oe.BOUNDS["delay_s"] = saved
    return float(ho.sse[kind])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=60)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--controls", type=int, nargs="*", default=[],
                    help="also these cases although they hit the truth (what the ratio is where the fit is right)")
    args = ap.parse_args()
    print("| case | profile | truth: family, pure delay | found: family, pure delay | error [samples] "
          "| held-out SSE, found [deg^2] | held-out SSE, true family with the true pure delay [deg^2] | ratio "
          "| best family with the true pure delay, ratio |")
    print("|---:|---|---|---|---:|---:|---:|---:|---|")
    for i in range(args.cases):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cfg, log, _ = make_case(i, args.duration)
            try:
                ident = identify(log)
            except NotIdentifiable:
                continue
            fit, true = ident.refined, cfg.sensor_model()
            err = (fit.model.delay_s - true.delay_s) * log.sample_rate_hz
            if abs(err) <= 2 and i not in args.controls:
                continue
            found = float(fit.holdout.sse[fit.model.kind])
            # the best any family does with the true pure delay (the true family first)
            pinned = {k: pinned_held_out_sse(k, true, fit, list(fit.stretches))
                      for k in dict.fromkeys((true.kind, fit.model.kind, "second_order"))}
            best = min(pinned, key=pinned.get)
        print(f"| {i} | {cfg.profile} | {true.kind.replace('_', ' ')}, {true.delay_s:.3f} s | "
              f"{fit.model.kind.replace('_', ' ')}, {fit.model.delay_s:.3f} s | {err:+.1f} | {found:.4g} | "
              f"{pinned[true.kind]:.4g} | {pinned[true.kind] / found:.3f} | {best.replace('_', ' ')}, "
              f"{pinned[best] / found:.3f} |", flush=True)


if __name__ == "__main__":
    main()
