"""report --params weighs the file's sensor model against the new log's own (tiltlog.sensor_choice).

Known truth from the independent rig of the held-out study (studies/indep_rig.py, its own physics):
its 40 s swing identifies as a pure delay (family none, the whole group delay as pure delay), the
failure that made swing-tuned files wrong on every other motion.
"""

from __future__ import annotations

import json
import math
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "studies"))
import indep_rig as ir  # noqa: E402

from cli_run import run  # noqa: E402
from tiltlog.analysis import analyse, run_one  # noqa: E402
from tiltlog.io import load_log  # noqa: E402
from tiltlog.io.params_file import read_params, write_params  # noqa: E402
from tiltlog.paramset import ParamSet  # noqa: E402
from tiltlog.render.markdown import metrics_dict  # noqa: E402
from tiltlog.render.schema import validate  # noqa: E402
from tiltlog.resolve import log_evidence, resolve_filter  # noqa: E402
from tiltlog.sensor_choice import choose_sensor  # noqa: E402
from tiltlog.sysid.holdout import held_out_sse  # noqa: E402
from tiltlog.sysid.identify import identify  # noqa: E402
from tiltlog.sysid.model import SensorModel  # noqa: E402

RIG = ir.RIGS[0]                       # FIR 45 taps at 75 Hz (a moving average of 0.6 s), 0.2 s, 100 Hz
TRUTH = ir.true_sensor(RIG)


@pytest.fixture(scope="module")
def rig_logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("rig")
    out = {}
    for k, motion in enumerate(("swing", "fast")):
        p = d / f"{motion}.csv"
        ir.write_csv(p, ir.record(RIG, motion, 40.0, 1000 + k))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out[motion] = (p, load_log(p))
    return out


@pytest.fixture(scope="module")
def swing_file(rig_logs, tmp_path_factory):
    """A params file identified on the swing, with a tuned-looking model table, written and read back."""
    ident = identify(rig_logs["swing"][1])
    tables = ParamSet(identified=ident.summary()).to_tables()
    tables["model"] = {"A1_deg2": 7.5, "q_angle_deg2_per_s": 0.5, "q_bias_dps2_per_s": 0.002, "beta_rad_s": 3.0}
    tables["recommended"] = "model"
    p = tmp_path_factory.mktemp("params") / "swing.toml"
    write_params(p, tables)
    return p, ParamSet.from_tables(read_params(p), source="swing.toml")


def test_the_swing_alone_gets_the_split_wrong(swing_file):
    """The premise: the file carries a wrong split (else the test below shows nothing)."""
    _, ps = swing_file
    fs = 100.0
    assert abs(ps.identified.delay_s - TRUTH.pure_delay_s) * fs > 10
    assert abs(ps.identified.group_delay_s - TRUTH.group_delay_s) * fs < 3
    # the file keeps the band and intervals it was identified with
    assert len(ps.identified.figures["excited_band_hz"]) == 2
    assert "delay_s" in ps.identified.figures["intervals"]


def test_a_swing_file_on_a_broadband_log_gives_way_to_the_logs_own_model(rig_logs, swing_file):
    _, fast = rig_logs["fast"]
    _, ps = swing_file
    own = identify(fast)
    c = choose_sensor(fast, ps, own)
    assert c.used == "log"
    assert c.identified.sensor == own.model
    assert abs(c.identified.delay_s - TRUTH.pure_delay_s) * fast.sample_rate_hz <= 2
    assert c.log_held_out_sse_deg2 < 0.2 * c.file_held_out_sse_deg2
    # the resolution weighs three candidates on the log's encoder; the tuned values are never replaced by
    # starting values: they run on the file's model, on the log's own, or the untuned defaults run
    r = resolve_filter("model", log_evidence(fast, ps, identify=True), ps)
    assert [x.name for x in r.candidates] == ["tuned", "tuned_log_model", "defaults"]
    assert r.ran != "tuned" and r.identified.sensor == own.model
    if r.ran == "tuned_log_model":
        assert r.params.A1_deg2 == 7.5 and r.origins["A1_deg2"].source == "tuned"
    else:
        assert r.params.A1_deg2 == 0.5 and r.origins["A1_deg2"].source == "default"
    assert ps.methods["model"]["A1_deg2"] == 7.5            # the file's ParamSet is not modified
    # and model's error on the new log drops by far against the file taken as is
    as_is = run_one("model", fast, ps.identified, ps, window=log_evidence(fast).window or None,
                    with_bandwidth=False).errors.rms_deg
    rms = dict((x.name, x.rms_deg) for x in r.candidates)
    assert rms["tuned"] == pytest.approx(as_is, rel=1e-12)
    assert min(rms.values()) < 0.5 * as_is


def test_without_an_encoder_the_files_model_is_used(rig_logs, swing_file):
    _, fast = rig_logs["fast"]
    _, ps = swing_file
    c = choose_sensor(replace(fast, encoder_deg=None), ps, None)
    assert c.used == "file" and c.identified is ps.identified
    assert "no encoder" in c.reason
    c = choose_sensor(fast, ps, None, "too little band")
    assert c.used == "file" and "too little band" in c.reason


def test_a_file_and_a_log_that_agree_run_the_logs_own_model(rig_logs):
    _, fast = rig_logs["fast"]
    own = identify(fast)
    # a file whose model is the log's own, nudged inside its intervals: they agree, and the log's own runs
    s = own.summary()
    iv = own.intervals
    nudged = replace(s.sensor, delay_s=0.5 * (s.sensor.delay_s + iv["delay_s"][1]))
    ps = ParamSet(identified=replace(s, sensor=nudged), source="near")
    c = choose_sensor(fast, ps, own)
    assert c.used == "log" and "agree within their 90 % intervals" in c.reason
    assert c.identified.sensor == own.model          # the log's own, not a mean of the two
    # an old file (no intervals) cannot be shown to agree: chosen by the held-out scores alone
    old = ParamSet(identified=replace(s, figures={k: v for k, v in s.figures.items() if k != "intervals"}),
                   source="old")
    c = choose_sensor(fast, old, own)
    assert "agree" not in c.reason and c.used in ("file", "log")


def test_a_tie_goes_to_the_model_whose_pure_delay_is_better_determined(rig_logs, monkeypatch):
    """Neither predicts clearly better: the log's own runs only when its delay interval is at most half the file's."""
    import tiltlog.sensor_choice as sc

    _, fast = rig_logs["fast"]
    own = identify(fast)
    s = own.summary()
    log_folds = np.asarray(own.refined.holdout.fold_sse[own.model.kind])
    monkeypatch.setattr(sc, "held_out_sse", lambda *a, **k: list(1.01 * log_folds))   # a tie: 1 % apart
    lo, hi = own.intervals["delay_s"]
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)

    def file_with_delay_interval(factor):
        # another family (so the two never "agree"), with a delay interval `factor` times the log's width
        figures = {**s.figures, "intervals": {**s.figures["intervals"],
                                              "delay_s": [mid - factor * half, mid + factor * half]}}
        return ParamSet(identified=replace(s, sensor=SensorModel("none", delay_s=s.sensor.group_delay_s),
                                           figures=figures), source="tie.toml")

    wide = choose_sensor(fast, file_with_delay_interval(2.5), own)
    assert wide.used == "log" and "pins the pure delay down better" in wide.reason
    assert wide.identified.sensor == own.model
    for factor in (1.5, 0.5):                      # not twice as wide, or narrower: the file's
        c = choose_sensor(fast, file_with_delay_interval(factor), own)
        assert c.used == "file" and "as well as its own identification" in c.reason
    # the file clearly better: its model, whatever the intervals say
    monkeypatch.setattr(sc, "held_out_sse", lambda *a, **k: list(0.5 * log_folds))
    assert choose_sensor(fast, file_with_delay_interval(2.5), own).used == "file"


def test_held_out_score_prefers_the_true_split(rig_logs):
    """held_out_sse is a real score: the true model beats one with the same group delay as pure delay."""
    _, fast = rig_logs["fast"]
    st = identify(fast).refined.stretches
    true = SensorModel("moving_average", delay_s=TRUTH.pure_delay_s, window_s=2 * (TRUTH.group_delay_s - TRUTH.pure_delay_s))
    wrong = SensorModel("none", delay_s=TRUTH.group_delay_s)
    a, b = held_out_sse(true, st), held_out_sse(wrong, st)
    assert len(a) == 5 and all(math.isfinite(v) for v in a)
    assert sum(a) < 0.2 * sum(b)


def test_report_params_says_which_model_it_used(rig_logs, swing_file, tmp_path):
    path, _ = rig_logs["fast"]
    p, _ = swing_file
    res = run("report", path, "--params", p, "-o", tmp_path / "r", "--methods", "tilt,model")
    assert "sensor model: log: this log's own identification predicts its tilt clearly better" in res.output
    metrics = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert validate(metrics) == []
    entry = metrics["logs"][0]
    assert entry["sensor_choice"]["used"] == "log"
    assert entry["methods"]["model"]["filter"]["ran"] != "tuned"
    assert "**Sensor model used: log**" in (tmp_path / "r" / "report.md").read_text()


def test_an_old_file_without_intervals_still_loads_and_runs(rig_logs, swing_file, tmp_path):
    _, fast = rig_logs["fast"]
    p, _ = swing_file
    tables = read_params(p)
    for k in ("intervals", "excited_band_hz"):
        tables["identified"].pop(k, None)
    write_params(tmp_path / "old.toml", tables)
    ps = ParamSet.from_tables(read_params(tmp_path / "old.toml"), source="old.toml")
    a = analyse(fast, paramset=ps, methods=["tilt", "model"])
    assert a.sensor_choice.used == "log"
    assert validate(metrics_dict([a], ["fast"])) == []
