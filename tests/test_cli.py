"""The command line end to end: every command on sample and simulated logs, and on bad input.

Each test asserts on what was printed or written (numbers, keys, files), not just the exit code.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tiltlog.io.params_file import read_params
from tiltlog.methods import METHODS
from cli_run import run

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"


@pytest.fixture(scope="module")
def swing_csv(tmp_path_factory):
    # A copy, so that every test can check the input is left untouched.
    d = tmp_path_factory.mktemp("logs")
    dst = d / "swing.csv"
    shutil.copy(SAMPLES / "swing.csv", dst)
    return dst


def test_info_json_has_the_promised_keys(swing_csv):
    res = run("info", swing_csv, "--json")
    d = json.loads(res.stdout)
    assert d["sample_rate_hz"] == 100.0
    assert d["n_samples"] == 6000 and d["duration_s"] == pytest.approx(60.0)
    assert set(d["channels"]) == {"tilt", "gyro", "encoder", "truth"}
    assert d["channels"]["tilt"]["update_rate_hz"] == pytest.approx(75, rel=0.03)


def test_info_text_names_sources_and_rates():
    res = run("info", SAMPLES / "swing.mcap")
    assert "/imu/data.angular_velocity.y" in res.stdout
    assert "rad/s" in res.stdout and "100 Hz" in res.stdout


@pytest.mark.parametrize(
    "content, message",
    [
        ("", "empty"),
        ("time_s,tilt_deg,gyro_dps\n", "header"),
        ("time_s,tilt_deg,gyro_dps\n0,1,2\n0.01,abc,2\n", "line 3"),
        ("time_s,foo,gyro_dps\n0,1,2\n", "tilt"),
    ],
)
def test_bad_csv_is_one_line_and_exit_2(tmp_path, content, message):
    p = tmp_path / "bad.csv"
    p.write_text(content)
    res = run("info", p, ok=False)
    assert res.exit_code == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("tiltlog: error:")
    assert message.lower() in lines[0].lower()
    assert "Traceback" not in res.output


def test_not_an_mcap(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_bytes(b"\x89MCAP0\r\nthis is not an mcap file at all")
    res = run("identify", p, ok=False)
    assert res.exit_code == 2 and "tiltlog: error:" in res.stderr


def test_simulate_then_identify_json_and_params(tmp_path):
    log = tmp_path / "sim.csv"
    res = run("simulate", "fast", "-o", log, "--duration-s", "90", "--seed", "3",
              "--tilt-filter", "first_order", "--tilt-bandwidth-hz", "0.5", "--lever-arm-m", "0")
    assert log.exists() and "wrote" in res.stdout
    params, bode = tmp_path / "p.toml", tmp_path / "bode.png"
    res = run("identify", log, "--json", "-o", params, "--plot", bode)
    d = json.loads(res.stdout)
    for key in ("sample_rate_hz", "delay_s", "delay_samples", "group_delay_s", "bandwidth_hz", "model",
                "gyro_bias_dps", "gyro_saturation_fraction", "quality"):
        assert key in d
    assert d["model"]["kind"] == "first_order"
    assert d["bandwidth_hz"] == pytest.approx(0.5, rel=0.1)
    assert d["gyro_bias_dps"] == pytest.approx(0.5, abs=0.1)
    table = read_params(params)["identified"]
    assert table["model"]["kind"] == "first_order"
    assert table["group_delay_s"] == pytest.approx(d["group_delay_s"])
    assert bode.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_identify_refuses_a_log_without_motion(tmp_path):
    t = np.arange(0, 60, 0.01)
    rng = np.random.default_rng(0)
    pd.DataFrame({"time_s": t, "tilt_deg": 3.0 + 0 * t, "gyro_dps": rng.normal(0, 0.1, t.size),
                  "encoder_deg": 3.0 + 0 * t}).to_csv(tmp_path / "still.csv", index=False)
    res = run("identify", tmp_path / "still.csv", ok=False)
    assert res.exit_code == 2 and "tiltlog: error:" in res.stderr


@pytest.fixture(scope="module")
def swing_report(swing_csv, tmp_path_factory):
    """``report`` of the swing log with every method, run once for the tests that read it: (dir, stdout)."""
    out = tmp_path_factory.mktemp("swing_report") / "rep"
    res = run("report", swing_csv, "-o", out)
    return out, res.stdout


@pytest.mark.slow
def test_fuse_json_agrees_with_report_metrics(swing_csv, swing_report):
    before = swing_csv.read_bytes()
    out, _ = swing_report
    metrics = json.loads((out / "metrics.json").read_text())
    entry = metrics["logs"][0]
    assert entry["window_s"][0] == pytest.approx(2.0)
    for method in ("paper", "model"):
        res = run("fuse", swing_csv, "--method", method, "--json")
        f = json.loads(res.stdout)
        assert f["rms_deg"] == pytest.approx(entry["methods"][method]["rms_deg"], rel=1e-12)
        assert f["max_deg"] == pytest.approx(entry["methods"][method]["max_deg"], rel=1e-12)
    assert swing_csv.read_bytes() == before  # input never modified


def test_report_writes_tables_and_figures(swing_report):
    out, stdout = swing_report
    md = (out / "report.md").read_text()
    assert "RMS error [deg]" in md and "max error [deg]" in md and "Recommendation" in md
    metrics = json.loads((out / "metrics.json").read_text())
    methods = metrics["logs"][0]["methods"]
    assert set(methods) == set(METHODS)  # every registered method, none named here (a new one needs no edit)
    # the paper's framing: fused beats the raw sensor by a wide margin on this log
    assert methods["paper"]["rms_deg"] < methods["tilt"]["rms_deg"] / 5
    rec = metrics["logs"][0]["recommended"]
    assert methods[rec]["rms_deg"] == min(methods[m]["rms_deg"] for m in methods if m not in ("tilt", "gyro"))
    for png in ("delay.png", "gyro_drift.png", "bode.png", "comparison.png", "errors.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"
        assert f"]({png})" in md
    assert "recommended" in stdout
    assert not list(out.glob(".*.tmp"))  # atomic writes leave no temp files


def test_report_without_encoder(tmp_path):
    df = pd.read_csv(SAMPLES / "swing.csv").drop(columns=["encoder_deg", "truth_deg"])
    p = tmp_path / "noenc.csv"
    df.to_csv(p, index=False)
    out = tmp_path / "rep"
    run("report", p, "-o", out)
    md = (out / "report.md").read_text()
    assert "no encoder" in md.lower() and "unavailable" in md.lower()
    m = json.loads((out / "metrics.json").read_text())["logs"][0]
    assert m["has_encoder"] is False
    assert all(v["rms_deg"] is None for v in m["methods"].values())
    assert not (out / "errors.png").exists() and (out / "comparison.png").exists()


def test_fuse_writes_estimate_csv_and_uses_flags(swing_csv, tmp_path):
    est = tmp_path / "est.csv"
    res = run("fuse", swing_csv, "--method", "mkf", "--delay", "40", "--A1", "2.0", "--json", "-o", est)
    f = json.loads(res.stdout)
    assert f["params"]["delay_samples"] == 40 and f["params"]["A1_deg2"] == 2.0
    df = pd.read_csv(est)
    # the source's time column, on the source's clock, then every quantity mkf has
    assert list(df.columns) == ["time_s", "theta_deg", "bias_dps"] and len(df) == 6000
    src = pd.read_csv(swing_csv)
    np.testing.assert_array_equal(df["time_s"].to_numpy(), src["time_s"].to_numpy()[:6000])
    assert np.isfinite(df["theta_deg"]).all()


def test_fuse_rejects_bad_delay(swing_csv):
    res = run("fuse", swing_csv, "--delay", "-3", ok=False)
    assert res.exit_code == 2


@pytest.mark.slow
def test_check_passes_then_fails_on_a_doctored_expectation(tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    shutil.copy(SAMPLES / "fast.csv", logs / "fast.csv")
    exp = logs / "expected.json"
    run("check", logs / "fast.csv", "--expected", exp, "--update")
    data = json.loads(exp.read_text())
    assert set(data["logs"]) == {"fast.csv"}
    res = run("check", "--expected", exp)
    assert "all within tolerance" in res.stdout
    data["logs"]["fast.csv"]["methods"]["paper"]["rms_deg"] /= 2  # pretend it used to be twice as good
    exp.write_text(json.dumps(data))
    res = run("check", "--expected", exp, ok=False)
    assert res.exit_code == 1
    assert "REGRESSION" in res.stdout and "paper.rms_deg" in res.stdout
    assert "model.rms_deg" not in res.stdout


@pytest.mark.slow
def test_tune_writes_params_that_fuse_and_report_use(tmp_path):
    run("simulate", "swing", "-o", tmp_path / "a.csv", "--duration-s", "45", "--seed", "1")
    run("simulate", "swing", "-o", tmp_path / "b.csv", "--duration-s", "45", "--seed", "2")
    params = tmp_path / "p.toml"
    res = run("tune", tmp_path / "a.csv", "--methods", "paper,model", "--validate", tmp_path / "b.csv",
              "-o", params, "--json")
    d = json.loads(res.stdout)
    assert d["recommended"] in ("paper", "model")
    for m in ("paper", "model"):
        assert d["methods"][m]["held_out_tuned_deg"] is not None and d["methods"][m]["held_out_start_deg"] is not None
        assert len(d["methods"][m]["held_out_rms_deg"]) == 1
    tables = read_params(params)
    assert tables["recommended"] == d["recommended"]
    chosen = d["methods"]["paper"]["chosen"]           # "tuned", or "start" when the search did not hold out
    assert tables["paper"]["A1_deg2"] == pytest.approx(d["methods"]["paper"][chosen]["A1_deg2"])
    f = json.loads(run("fuse", tmp_path / "b.csv", "--params", params, "--json").stdout)
    assert f["method"] == d["recommended"]
    # fuse runs the one resolution: on a log with an encoder, the best of the file's tuned values and the untuned
    # defaults on this log (issue 21) -- never worse than the tuned file as tune replayed it held out
    best = min(c["rms_deg"] for c in f["filter"]["candidates"])
    assert f["rms_deg"] == pytest.approx(best, rel=1e-9)
    assert f["rms_deg"] <= d["methods"][d["recommended"]]["held_out_rms_deg"][0] * (1 + 1e-9)
    out = tmp_path / "rep"
    run("report", tmp_path / "b.csv", "--params", params, "-o", out)
    assert "(defaults, for comparison)" in (out / "report.md").read_text()


def test_bad_params_file_is_one_line(tmp_path, swing_csv):
    p = tmp_path / "p.toml"
    p.write_text("[paper]\nbeta_rad_s = -1\n")
    res = run("fuse", swing_csv, "--params", p, ok=False)
    assert res.exit_code == 2 and "beta_rad_s" in res.stderr
    p.write_text("[nonsense]\nx = 1\n")
    res = run("fuse", swing_csv, "--params", p, ok=False)
    assert res.exit_code == 2 and "unknown table" in res.stderr


@pytest.mark.parametrize("name", ["swing", "fast"])
def test_one_answer_through_csv_and_ros2_mcap(name):
    a = json.loads(run("fuse", SAMPLES / f"{name}.csv", "--method", "model", "--json").stdout)
    b = json.loads(run("fuse", SAMPLES / f"{name}.mcap", "--method", "model", "--json").stdout)
    # ROS 2 stores rad and rad/s: the deg round trip differs in the last bit, which the
    # identification's optimiser carries to ~1e-9 in the fitted model.
    assert a["rms_deg"] == pytest.approx(b["rms_deg"], rel=1e-6)
    assert a["max_deg"] == pytest.approx(b["max_deg"], rel=1e-6)
    for k, v in a["params"].items():
        assert (b["params"][k] == pytest.approx(v, rel=1e-6)) if isinstance(v, float) else b["params"][k] == v


@pytest.mark.slow
def test_fuse_model_rebuilds_clipped_peaks_and_the_flag_overrides_it():
    fast = SAMPLES / "fast.csv"               # its gyro clips at ~75 deg/s in ~1 % of the samples
    auto = json.loads(run("fuse", fast, "--method", "model", "--json").stdout)
    assert auto["params"]["gyro_range_dps"] == pytest.approx(75.06, abs=0.05)
    off = json.loads(run("fuse", fast, "--method", "model", "--gyro-range", "1e6", "--json").stdout)
    assert off["params"]["gyro_range_dps"] == 1e6
    assert auto["rms_deg"] < off["rms_deg"]
    paper = json.loads(run("fuse", fast, "--method", "paper", "--json").stdout)
    assert paper["params"]["gyro_range_dps"] is None    # inf: the paper's filters do not rebuild
    assert run("fuse", fast, "--gyro-range", "-1", ok=False).exit_code == 2


def test_version_is_the_package_version():
    """The version is written once (``tiltlog/_version.py``): ``pyproject.toml`` reads it, ``--version`` says it."""
    import re
    from pathlib import Path

    import tiltlog

    text = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
    assert re.search(r'^version = "', text, re.M) is None and 'dynamic = ["version"]' in text
    assert 'version = { attr = "tiltlog._version.__version__" }' in text
    assert run("--version").output.strip() == f"tiltlog, version {tiltlog.__version__}"
