"""Tuning that holds on the next log (issue 10): tune on one motion, hold out the other motions.

    python studies/tune_motions.py [--duration 60] [--only TEXT] [--json]

For each simulated rig (``tiltlog simulate``'s rig model), one log per motion profile
(``one-direction`` seed 1, ``swing`` seed 2, ``fast`` seed 3). Each log in turn is identified and
tuned (``tiltlog tune`` with its held-out rule); the params file it writes is applied to each log
of the *other* motions as ``report --params`` applies it (the file's sensor model, its
recommended method and table). Per held-out log:

* ``recommended``: the file's recommended method with the file's parameters;
* ``paper default``: the paper's pipeline with the paper's default parameters and that log's
  own identified group delay (what ``report`` without a file runs);
* ``model untuned``: ``model`` identified on that log with the data-driven starting values;
* ``model file start`` (modelF): ``model`` with the file's identification and the tuning log's
  starting values, untuned: what the travelling identification alone gives (rec vs modelF is what
  tuning added; modelF vs modelU is what identifying on another motion cost).

Targets: recommended <= 0.5 x paper default, and <= 1.05 x model untuned.
"""

from __future__ import annotations

import argparse
import json
import statistics

from tiltlog.errors import NotIdentifiable
from tiltlog.filters import default_params, run_method
from tiltlog.metrics import error_metrics, evaluation_window
from tiltlog.paramset import Identified, ParamSet
from tiltlog.resolve import log_evidence, resolve_filter
from tiltlog.simulate import RigConfig, simulate
from tiltlog.sysid.identify import identify
from tiltlog.tune import identify_for_tuning, method_start, starting_params, tune

RIGS = {
    "default (MA 0.6 s, 0.2 s, 100 Hz)": {},
    "1st order 0.16 Hz, 0.1 s": dict(tilt_filter="first_order", tilt_bandwidth_hz=0.16, tilt_delay_s=0.1),
    "2nd order 0.3 Hz, 0.3 s, 200 Hz": dict(tilt_filter="second_order", tilt_bandwidth_hz=0.3, tilt_delay_s=0.3,
                                             gyro_rate_hz=200.0, encoder_rate_hz=200.0, truth_rate_hz=200.0),
    "1st order 0.5 Hz, 0.25 s, noisy": dict(tilt_filter="first_order", tilt_bandwidth_hz=0.5, tilt_delay_s=0.25,
                                            tilt_noise_deg=0.3, gyro_noise_dps=0.4),
    "no lag, pure delay 0.25 s, tilt 20 Hz": dict(tilt_filter="none", tilt_delay_s=0.25, tilt_rate_hz=20.0),
    "gyro rail 40 deg/s": dict(gyro_range_dps=40.0),
}
PROFILES = (("one-direction", 1), ("swing", 2), ("fast", 3))



def resolve_params(method, log, identified, paramset=None):
    """The one resolution (tiltlog.resolve) of ``identified`` + ``paramset``'s table on ``log``, as it is."""
    from dataclasses import replace

    ps = replace(paramset, identified=identified) if paramset is not None else ParamSet(identified=identified)
    return resolve_filter(method, log_evidence(log, ps, identify=False), ps, choose=False).params

def _rms(method, log, params, sensor) -> float:
    w = evaluation_window(log.n_samples, log.sample_rate_hz, 2.0)
    return error_metrics(run_method(method, log, params, sensor).theta_deg, log.encoder_deg, w).rms_deg


def study(duration_s: float, only: str = "") -> list[dict]:
    rows = []
    for name, opts in RIGS.items():
        if only and only not in name:
            continue
        logs = {p: simulate(RigConfig(profile=p, duration_s=duration_s, seed=s, **opts)).to_log() for p, s in PROFILES}
        own = {}
        for p, lg in logs.items():
            try:
                own[p] = Identified.from_identification(identify(lg))
            except NotIdentifiable as exc:
                print(f"{name:<40} {p}: not identifiable ({exc}); left out", flush=True)
        for p_tune, log_tune in logs.items():
            if p_tune not in own:
                continue
            ident = identify_for_tuning([log_tune])
            res = tune([log_tune], ident)
            ps = ParamSet.from_tables(res.paramset().to_tables(), source="tuned")
            for p_held, log in logs.items():
                if p_held == p_tune or p_held not in own:
                    continue
                rec = ps.recommended
                got = _rms(rec, log, resolve_params(rec, log, ps.identified, ps), ps.identified.sensor)
                oi = own[p_held]
                pd = _rms("paper", log, default_params(log, oi.sensor, oi.group_delay_samples(log.sample_rate_hz)),
                          oi.sensor)
                st = method_start(starting_params(log, oi), "model", log, oi)
                mu = _rms("model", log, resolve_params("model", log, oi, ParamSet(methods={"model": st})), oi.sensor)
                # what the file's identification alone gives: model with the tuning log's starting values
                fs_ = ParamSet(identified=ps.identified, methods={"model": res.methods["model"].start})
                mf = _rms("model", log, resolve_params("model", log, ps.identified, fs_), ps.identified.sensor)
                rows.append(dict(rig=name, tuned_on=p_tune, held_out=p_held, recommended=rec,
                                 kept_start=res.methods[rec].kept_start,
                                 rec_rms=got, paper_default_rms=pd, model_untuned_rms=mu, model_file_start_rms=mf,
                                 vs_paper=got / pd, vs_model=got / mu))
                print(f"{name:<40} {p_tune:>13} -> {p_held:<13} {rec:<8}{'*' if rows[-1]['kept_start'] else ' '} "
                      f"{got:7.3f} {pd:7.3f} {mu:7.3f}  {got / pd:5.2f} {got / mu:5.2f}  {mf:7.3f}", flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--only", default="")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    print(f"{'rig':<40} {'tuned on':>13} -> {'held out':<13} {'rec.':<9} {'rec':>7} {'paperD':>7} {'modelU':>7}"
          f"  {'/pap':>5} {'/mod':>5}  {'modelF':>7}   (* = starting values kept)")
    rows = study(args.duration, args.only)
    ok_p = sum(r["vs_paper"] <= 0.5 for r in rows)
    ok_m = sum(r["vs_model"] <= 1.05 for r in rows)
    print(f"\n{len(rows)} held-out cases: <= 0.5 x paper default in {ok_p}; <= 1.05 x untuned model in {ok_m}; "
          f"median ratio to paper default {statistics.median(r['vs_paper'] for r in rows):.2f}, "
          f"to untuned model {statistics.median(r['vs_model'] for r in rows):.2f}")
    if args.json:
        print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
