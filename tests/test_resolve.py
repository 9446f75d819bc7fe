"""One resolution (issue 21 item 1): fuse, report, check, tune and export run the same filter for the same log, file
and method, and say where every value came from (tiltlog.resolve)."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest

from cli_run import run
from tiltlog.io import load_log
from tiltlog.io.params_file import read_params, write_params
from tiltlog.methods import METHODS
from tiltlog.paramset import ParamSet
from tiltlog.render.schema import validate
from tiltlog.resolve import SOURCES, log_evidence, resolve_filter

ROOT = Path(__file__).resolve().parents[1]
FAST, SWING = ROOT / "sample_logs" / "fast.csv", ROOT / "sample_logs" / "swing.csv"


@pytest.fixture(scope="module")
def tuned_file(tmp_path_factory):
    """identify -o on the fast log plus tuned-looking tables (what tune -o writes), read back."""
    d = tmp_path_factory.mktemp("p")
    p = d / "fast.toml"
    run("identify", FAST, "-o", p)
    tables = read_params(p)
    tables["paper"] = {"beta_rad_s": 0.6, "A1_deg2": 0.3, "delay_s": 0.45}
    tables["model"] = {"A1_deg2": 0.2, "q_angle_deg2_per_s": 2e-3}
    tables["recommended"] = "model"
    write_params(p, tables)
    return p


@pytest.mark.slow
def test_report_rows_equal_fuse_json_for_every_method(tuned_file, tmp_path):
    """report --params's RMS row equals fuse --params --json's RMS to 1e-9, for every method (and check's)."""
    out = tmp_path / "r"
    run("report", SWING, "--params", tuned_file, "-o", out)
    metrics = json.loads((out / "metrics.json").read_text())
    assert validate(metrics) == []
    entry = metrics["logs"][0]
    for m in METHODS:
        fused = json.loads(run("fuse", SWING, "--params", tuned_file, "--method", m, "--json").stdout)
        assert fused["rms_deg"] == pytest.approx(entry["methods"][m]["rms_deg"], abs=1e-9, rel=0), m
        assert fused["filter"]["ran"] == entry["methods"][m]["filter"]["ran"], m
        assert fused["params"] == entry["methods"][m]["params"], m
    md = (out / "report.md").read_text()
    assert "### Where each value came from" in md
    assert "| model | " in md and "Which values ran, decided on this log's encoder" in md


def test_provenance_names_every_value_and_its_source(tuned_file):
    log = load_log(str(SWING))
    ps = ParamSet.from_tables(read_params(tuned_file), source="fast.toml")
    ev = log_evidence(log, ps, identify=True)
    for m in ("paper", "model", "kf"):
        r = resolve_filter(m, ev, ps, {"q_bias_dps2": 1e-9})
        from tiltlog.filters import params_used

        assert set(params_used(m)) | {"sample_rate_hz"} <= set(r.origins)
        assert all(o.source in SOURCES for o in r.origins.values())
        assert r.origins["q_bias_dps2"].source == "flag" and r.params.q_bias_dps2 == 1e-9
        assert r.origins["sample_rate_hz"].source == "log"
        assert [c.name for c in r.candidates][0] == "tuned" and "defaults" in [c.name for c in r.candidates]
        assert r.ran in {c.name for c in r.candidates}
        best = min(c.rms_deg for c in r.candidates)
        assert dict((c.name, c.rms_deg) for c in r.candidates)[r.ran] == best
        if r.ran == "tuned":
            assert r.origins["A1_deg2"].source == "tuned" and r.origins["A1_deg2"].detail == f"[{m}] of fast.toml" \
                or m == "kf"
        d = r.to_dict()
        assert d["provenance"]["q_bias_dps2"] == {"value": 1e-9, "source": "flag", "detail": "given"}
    # the file as it is (no encoder to weigh it on): the tuned values, the file's model, no candidates
    calm = resolve_filter("paper", log_evidence(dataclasses.replace(log, encoder_deg=None), ps), ps)
    assert calm.ran == "tuned" and calm.candidates == () and calm.params.beta_rad_s == 0.6
    assert calm.origins["beta_rad_s"].source == "tuned" and calm.origins["A2_deg2"].source == "default"
    assert calm.origins["delay_samples"].source == "tuned" and calm.params.delay_samples == 45
    # the log's own rail wins over the file's for model, said as this log's evidence
    fast = load_log(str(FAST))
    r = resolve_filter("model", log_evidence(fast, ps, identify=False), ps, choose=False)
    assert r.origins["gyro_range_dps"].source == "log" and math.isfinite(r.params.gyro_range_dps)


def test_without_a_file_the_defaults_run_on_the_logs_own_identification():
    log = load_log(str(SWING))
    r = resolve_filter("paper", log)
    assert r.ran == "defaults" and r.origins["delay_samples"].source == "identified"
    assert "this log's own identification" in r.origins["delay_samples"].detail
    assert r.origins["beta_rad_s"].source == "default" and r.params.beta_rad_s == 1.0
