"""The held-out study's tables (studies/heldout_tables.py): targets, counts and refusals read right."""

from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "studies"))
import heldout_tables as ht  # noqa: E402


def _row(rec, paper, model0, error=""):
    return {"family": "indep", "rig": "R9 test", "tuned_on": "swing", "held_out": "fast", "recommended": "model",
            "error": error, "rec_deg": rec, "paper_deg": paper, "model0_deg": model0, "tilt_deg": 5.0,
            "gyro_deg": 9.0, "tuned_rms_deg": 0.1}


def test_targets_pass_fail_and_unknown():
    table = ht.rig_table([_row(0.4, 1.0, 0.39), _row(0.6, 1.0, 0.5), _row(0.3, 1.0, math.nan)])
    lines = table.splitlines()[2:]
    assert lines[0].endswith("| ok ok |")  # 0.4 <= 0.5 x 1.0 and 0.4 <= 1.05 x 0.39
    assert lines[1].endswith("| **paper** **model0** |")
    assert lines[2].endswith("| ok model0 n/a |")  # no model0: not counted as a pass nor as a failure


def test_summary_counts_refusals_apart():
    rows = [_row(0.4, 1.0, 0.5), _row(math.nan, 1.0, 0.5, error="NotIdentifiable: too little band: only 6 bins")]
    line = ht.summary(rows).splitlines()[2]
    assert line.startswith("| indep | 2 | 1 | 1 | 1 of 1 |")  # the refused log has no rec to compare
    assert "refused: NotIdentifiable: too little band |" in ht.rig_table(rows)


def test_ident_counts_per_true_family():
    base = {"rig": "R9 x", "motion": "fast", "rate_hz": 100.0, "true_pure_delay_s": 0.2, "true_group_delay_s": 0.5,
            "true_bandwidth_hz": 1.0, "error": ""}
    rows = [dict(base, true_kind="first_order", kind="first_order", pure_delay_s=0.215, group_delay_s=0.5,
                 bandwidth_hz=1.1),
            dict(base, true_kind="first_order", kind="second_order", pure_delay_s=0.25, group_delay_s=0.5,
                 bandwidth_hz=1.3),
            dict(base, true_kind="moving_average", error="NotIdentifiable: log too short: 20 s")]
    counts = ht.ident_counts(rows).splitlines()
    assert counts[2] == "| first_order | 2 | 0 | 1 | 1 | 1 |"
    assert counts[3] == "| moving_average | 1 | 1 | 0 | 0 | 0 |"
    assert counts[4] == "| all | 3 | 1 | 1 | 1 | 1 |"


def test_broad_multi_table_targets_and_refusals():
    base = {"split": "leave-one-out", "tuned_on": "broad_01_y+broad_04_x", "held_out": "broad_05_x",
            "recommended": "model", "error": "", "tilt_deg": 4.0, "gyro_deg": 3.0, "paper_deg": 2.0, "model0_deg": 1.0}
    rows = [dict(base, rec_deg=1.4, sensor_used="log"), dict(base, rec_deg=1.6),
            dict(base, rec_deg=math.nan, recommended="", error="ParamsError: nothing to tune")]
    lines = ht.broad_multi_table(rows).splitlines()
    assert lines[2].endswith("| 01_y+04_x | broad_05_x | model | log | 1.400 | 4.00 | 3.00 | 2.000 | 1.000 | 0.47 | ok |")
    assert "| model | - | 1.600 |" in lines[3]          # a row without the sensor choice (an older run)
    assert lines[3].endswith("| 0.53 | **missed** |")  # against the better of tilt (4) and gyro (3)
    assert lines[4].endswith("| refused: ParamsError: nothing to tune |")
    assert lines[-1] == "rec <= 0.5 x the better of tilt and gyro on 1 of 3 held-out logs"
