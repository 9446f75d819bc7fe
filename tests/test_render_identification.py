"""What the report says about the identification: 90 % intervals, excited band, family, the delay/lag warning.

report.md's identification table and metrics.json's ``identify`` entry (against its JSON Schema), and the
gyro scale in ``tune``'s text. Logs: the shipped swing log, and a slow run whose pure delay and lag cannot be
told apart (the warning must be shown once, set apart from the other warnings).
"""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import pytest

import tiltlog
from sysid_sim import slow_pure_delay_log
from tiltlog.io.params_file import read_params
from tiltlog.paramset import ParamSet
from tiltlog.render.markdown import metrics_dict, render_markdown
from tiltlog.render.schema import validate
from tiltlog.render.tune_text import format_tuning
from tiltlog.sysid.band import SEPARATION_WARNING_START

ROOT = Path(__file__).resolve().parents[1]


def _row(md: str, name: str) -> list[str]:
    (line,) = [ln for ln in md.splitlines() if ln.startswith(f"| {name} |")]
    return [c.strip() for c in line.strip("|").split("|")]


@pytest.fixture(scope="module")
def swing():
    return tiltlog.analyse(tiltlog.load(ROOT / "sample_logs" / "swing.csv"))


@pytest.fixture(scope="module")
def slow():
    """A pure-delay tilt on two slow sinusoids (0.1, 0.17 Hz): the group delay is known, its split is not."""
    return tiltlog.analyse(slow_pure_delay_log())


def test_the_table_shows_every_interval_the_identification_has(swing):
    md = render_markdown([swing], ["swing"], [{}])
    d = swing.identify_dict()
    iv = d["intervals"]
    assert _row(md, "quantity") == ["quantity", "value", "90 % interval"]
    for name, key, scale, spec, unit in (("pure delay", "delay_s", 1e3, ".1f", " ms"),
                                         ("group delay at low frequency", "group_delay_s", 1e3, ".1f", " ms"),
                                         ("-3 dB bandwidth of the tilt sensor", "bandwidth_hz", 1.0, ".3g", " Hz"),
                                         ("gyro lag", "gyro_lag_s", 1e3, ".1f", " ms"),
                                         ("gyro scale", "gyro_scale", 1.0, ".4f", "")):
        lo, hi = iv[key]
        assert _row(md, name)[2] == f"{format(lo * scale, spec)}-{format(hi * scale, spec)}{unit}", name
    if swing.identified.sensor.accel_s2 > 0:
        lo, hi = iv["lever_arm_m"]
        assert _row(md, "dynamic acceleration")[2] == f"{100 * lo:.1f}-{100 * hi:.1f} cm"
    for k in swing.identified.sensor.params():
        assert f"{k} {iv[k][0]:.4g}-{iv[k][1]:.4g}" in _row(md, "sensor model")[2]
    band = d["excited_band_hz"]
    assert _row(md, "excited band")[1] == f"{band[0]:.3g}-{band[1]:.3g} Hz (coherence significant)"
    fam = _row(md, "lag family")[1]
    assert d["family_chosen_by"] == "held_out" and "chosen by held-out prediction" in fam
    assert fam.startswith(swing.identified.sensor.kind.replace("_", " "))
    # each delay row states the value the interval is about, inside it
    assert iv["delay_s"][0] <= swing.identified.delay_s <= iv["delay_s"][1]


def test_metrics_json_carries_them_and_meets_its_schema(swing, slow):
    m = metrics_dict([swing, slow], ["swing", "slow"])
    assert validate(m) == []
    a, b = (e["identify"] for e in m["logs"])
    for key in ("delay_s", "group_delay_s", "bandwidth_hz", "gyro_lag_s", "gyro_scale"):
        lo, hi = a["intervals"][key]
        assert lo < hi and math.isfinite(lo)
    assert a["interval_level"] == 0.9 and len(a["excited_band_hz"]) == 2
    assert a["family_chosen_by"] == "held_out" and a["family_equivalent"]
    assert a["delay_lag_warning"] is None
    assert b["delay_lag_warning"].startswith(SEPARATION_WARNING_START) and b["delay_lag_warning"] in b["warnings"]
    # what the schema refuses
    bad = dict(m, logs=[dict(m["logs"][0], identify=dict(a, family_chosen_by="guess",
                                                          intervals={"delay_s": [0.1, 0.2, 0.3]}))])
    errs = validate(bad)
    assert any("family_chosen_by" in e for e in errs) and any("intervals.delay_s: 3 items" in e for e in errs)


def test_the_delay_lag_warning_is_shown_once_and_set_apart(slow, swing):
    w = slow.identify_dict()["delay_lag_warning"]
    assert w and "record a faster run" in w
    md = render_markdown([slow], ["slow"], [{}])
    assert md.count("> **Pure delay or lag?** " + w[0].upper() + w[1:]) == 1
    assert md.count(w[1:]) == 1                                  # not repeated among the warnings
    assert "Pure delay or lag?" not in render_markdown([swing], ["swing"], [{}])


def test_a_report_from_a_params_file_shows_the_same_intervals(swing, tmp_path):
    from click.testing import CliRunner

    from tiltlog.cli import cli

    p = tmp_path / "p.toml"
    res = CliRunner().invoke(cli, ["identify", str(ROOT / "sample_logs" / "swing.csv"), "-o", str(p)])
    assert res.exit_code == 0, res.output
    again = tiltlog.analyse(tiltlog.load(ROOT / "sample_logs" / "swing.csv"), p, methods=["kf"])
    # the file's model and the log's own (the same log) agree within their intervals: the log's own runs
    assert again.sensor_choice is not None and again.sensor_choice.used == "log"
    md, ref = render_markdown([again], ["swing"], [{}]), render_markdown([swing], ["swing"], [{}])
    for name in ("pure delay", "group delay at low frequency", "gyro lag", "gyro scale"):
        assert _row(md, name)[1] == _row(ref, name)[1], name
        assert _row(md, name)[2] == _row(ref, name)[2], name
    assert "keeps no intervals" not in md and "**Sensor model used: log**" in md
    # the file itself keeps the intervals and the excited band (ParamSet.to_tables)
    ps = ParamSet.from_tables(read_params(p))
    assert ps.identified.figures["intervals"]["delay_s"] == pytest.approx(swing.identify_dict()["intervals"]["delay_s"])
    assert ps.identified.figures["excited_band_hz"] == pytest.approx(swing.identify_dict()["excited_band_hz"])
    assert ("chosen by held-out prediction (blocked cross-validation in time, one-standard-error rule)"
            in _row(md, "lag family")[1])
    assert validate(metrics_dict([again], ["swing"])) == []


def _tuned(method, **params):
    from tiltlog.tune import SEARCH_SPACE, MethodTuning

    table = {k: 1.0 for k in SEARCH_SPACE[method]} | {"delay_s": 0.2, "gyro_lag_s": 0.0, **params}
    return MethodTuning(method, table, table, rms_start_deg=1.0, rms_tuned_deg=0.5, held_out_start_deg=1.0,
                        held_out_tuned_deg=0.6, held_out_how="alternate time blocks", at_bound=(), evaluations=10)


def test_tune_text_shows_the_gyro_scale_used():
    res = SimpleNamespace(start=SimpleNamespace(sources={}), paper_default_rms_deg=2.0, paper_default_held_out_deg=[],
                          recommended="model", recommend_reason="lowest held-out RMS", advice="",
                          methods={"kf": _tuned("kf"), "model": _tuned("model", gyro_scale=0.9)})
    text = format_tuning(res, ["log.csv"], [])
    (model_row,) = [ln for ln in text.splitlines() if ln.startswith("model ")]
    (kf_row,) = [ln for ln in text.splitlines() if ln.startswith("kf ")]
    assert "gyro scale 0.9" in model_row and "gyro scale" not in kf_row
    assert "gyro scale used: 0.9 by model; 1 by kf (the rate divided by it)" in text
    res.methods["model"] = _tuned("model")
    assert "gyro scale used: 1 by every method" in format_tuning(res, ["log.csv"], [])
