"""``tiltlog survey`` / ``tiltlog.survey``: one row per log, a bad log a row, resumable, the same on every executor,
and the out-of-family rule naming the planted units and no other."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import tiltlog
from cli_run import run
from sysid_sim import simulate_log
from tiltlog.population.family import FIGURES, FamilyRule, out_of_family
from tiltlog.population.row import ROW_FIELDS, SurveyOptions, SurveyRow, log_digest, survey_one
from tiltlog.population.run import STORE_NAME, Store, expand_paths, plan
from tiltlog.sysid.model import SensorModel


def write_unit(path: Path, seed: int, delay_s: float = 0.15, duration_s: float = 30.0, gyro_scale: float = 1.0) -> Path:
    """A simulated unit of one rig (known truth: first-order 1 Hz lag, ``delay_s``) as a CSV of the default names."""
    log, _truth = simulate_log(seed, SensorModel("first_order", delay_s=delay_s, tau_s=1 / (2 * np.pi * 1.0)),
                               rate_hz=100.0, duration_s=duration_s, band_hz=(0.05, 2.5), rest_s=3.0,
                               gyro_scale=gyro_scale)
    pd.DataFrame({"time_s": log.t_s, "tilt_deg": log.tilt_deg, "gyro_dps": log.gyro_dps,
                  "encoder_deg": log.encoder_deg}).to_csv(path, index=False)
    return path


@pytest.fixture(scope="module")
def units(tmp_path_factory):
    d = tmp_path_factory.mktemp("units")
    return [write_unit(d / f"unit{i}.csv", seed=10 + i, duration_s=20.0) for i in range(2)]


def _rows(**kw):
    return [SurveyRow(log=f"u{i}", **{k: (v[i] if isinstance(v, list) else v) for k, v in kw.items()}).to_dict()
            for i in range(len(next(v for v in kw.values() if isinstance(v, list))))]


# ------------------------------------------------------------------------------------------ the rule
def test_the_rule_names_the_planted_unit_and_no_other():
    rng = np.random.default_rng(0)
    delay = list(0.20 + 0.004 * rng.standard_normal(40))
    delay[7] = 0.30
    rows = _rows(delay_s=delay, delay_low_s=[d - 0.01 for d in delay], delay_high_s=[d + 0.01 for d in delay])
    outliers, summaries = out_of_family(rows)
    assert [(o.log, o.figure.column) for o in outliers] == [("u7", "delay_s")]
    assert outliers[0].z > 3.5
    s = next(s for s in summaries if s.figure.column == "delay_s")
    assert s.judged and s.band[0] < 0.2 < s.band[1] < 0.3
    assert "u7" in outliers[0].describe() and "above" in outliers[0].describe()


def test_a_unit_whose_interval_reaches_the_band_is_not_named():
    delay = [0.2, 0.201, 0.199, 0.2, 0.202, 0.198, 0.3]
    low = [d - 0.005 for d in delay]
    high = [d + 0.005 for d in delay]
    low[-1], high[-1] = 0.15, 0.45  # too uncertain to tell
    outliers, _ = out_of_family(_rows(delay_s=delay, delay_low_s=low, delay_high_s=high))
    assert outliers == []
    low[-1], high[-1] = 0.28, 0.32
    outliers, _ = out_of_family(_rows(delay_s=delay, delay_low_s=low, delay_high_s=high))
    assert [o.log for o in outliers] == ["u6"]


def test_the_outliers_do_not_hide_themselves():
    """Three of ten far out: a mean +- 3 sd rule would flag none of them (they inflate the sd); the MAD rule flags all."""
    bias = [0.5, 0.52, 0.48, 0.51, 0.49, 0.5, 0.53, 3.0, 3.2, 2.9]
    outliers, _ = out_of_family(_rows(gyro_bias_dps=bias))
    assert sorted(o.log for o in outliers) == ["u7", "u8", "u9"]
    b = np.array(bias)
    assert not (np.abs(b - b.mean()) > 3 * b.std()).any()


def test_small_populations_and_floors():
    outliers, summaries = out_of_family(_rows(gyro_bias_dps=[0.5, 0.5, 3.0, 0.5]))  # 4 < min_logs
    assert outliers == [] and not summaries[0].judged
    # identical units: the floor (2 % of the median, the figure's resolution) keeps a 1 % unit in family
    outliers, _ = out_of_family(_rows(gyro_scale=[1.0] * 9 + [1.01]))
    assert outliers == []
    outliers, _ = out_of_family(_rows(gyro_scale=[1.0] * 9 + [1.2]))
    assert [o.log for o in outliers] == ["u9"]
    # failed rows are not part of the population
    rows = _rows(gyro_bias_dps=[0.5] * 6) + [SurveyRow(log="bad", error="no such file").to_dict()]
    assert out_of_family(rows)[1][0].n == 6
    assert {f.column for f in FIGURES} <= set(ROW_FIELDS)


def test_k_grows_with_the_population_so_chance_names_few():
    rule = FamilyRule()
    assert rule.k_for(10) == 3.5 and rule.k_for(100) == 3.5
    assert 3.6 < rule.k_for(200) < 3.7 and 4.0 < rule.k_for(1000) < 4.1
    # 400 normal in-family units x 50 populations: a unit named in at most ~5 % of them (+ sampling slack)
    rng = np.random.default_rng(1)
    named = sum(bool(out_of_family(_rows(gyro_bias_dps=list(0.5 + 0.3 * rng.standard_normal(400))))[0])
                for _ in range(50))
    assert named <= 6


# ---------------------------------------------------------------------------------------- the store
def test_store_keeps_rows_and_skips_a_line_cut_by_a_kill(tmp_path):
    st = Store(tmp_path)
    st.append("k1", SurveyRow(log="a", delay_s=0.2))
    st.append(None, SurveyRow(log="b", error="no such file"))  # not resumable: not stored
    st.append("k2", SurveyRow(log="c", error="line 3: bad"))
    with open(st.path, "a") as f:
        f.write('{"key": "k3", "row": {"log": "d", "del')  # killed mid-line
    again = Store(tmp_path)
    done = again.load()
    assert set(done) == {"k1", "k2"} and again.dropped_lines == 1
    assert SurveyRow.from_dict(done["k1"]).delay_s == 0.2


def test_keys_follow_content_and_options(tmp_path, units):
    a = tmp_path / "a.csv"
    a.write_bytes(units[0].read_bytes())
    opts = SurveyOptions.with_params(None)
    assert opts.key(log_digest(a)) == opts.key(log_digest(units[0]))  # renamed: the same log
    assert SurveyOptions.with_params(None, skip_s=5.0).key(log_digest(a)) != opts.key(log_digest(a))
    a.write_bytes(units[0].read_bytes() + b"\n")
    assert opts.key(log_digest(a)) != opts.key(log_digest(units[0]))
    t, = plan([str(tmp_path / "missing.csv")], opts)
    assert t.key is None


def test_expand_paths(tmp_path, units):
    for i in range(3):
        (tmp_path / f"x{i}.csv").write_text("t\n")
    got = expand_paths([str(tmp_path / "x*.csv"), str(tmp_path / "x0.csv"), "plain.csv"])
    assert [Path(p).name for p in got] == ["x0.csv", "x1.csv", "x2.csv", "plain.csv"]
    with pytest.raises(tiltlog.TiltlogError, match="no log matches"):
        expand_paths([str(tmp_path / "nothing*.csv")])


def test_a_bad_log_is_a_row(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,tilt_deg,gyro_dps\n0,abc,1\n")
    row = survey_one(str(bad), SurveyOptions())
    assert row.error and "abc" in row.error and not row.error.startswith(str(bad))
    assert row.delay_s is None and row.log == str(bad)


# ------------------------------------------------------------------------------------------ end to end
def test_survey_writes_a_row_per_log_and_a_bad_log_is_a_row(tmp_path, units):
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,tilt_deg,gyro_dps\n0,1,1\n0.01,abc,1\n")
    before = {p: p.read_bytes() for p in [*units, bad]}
    out = tmp_path / "survey"
    res = run("survey", *units, bad, "-o", out, "--jobs", "1", "--methods", "paper,model", ok=False)
    assert res.exit_code == 2, res.output + res.stderr
    assert "1 of 3 logs could not be analysed" in res.stderr
    assert {p.name for p in out.iterdir()} >= {"survey.csv", "survey.parquet", "survey.json", "survey.md",
                                              "survey.png", STORE_NAME}
    frame = pd.read_csv(out / "survey.csv")
    assert list(frame["log"]) == [str(p) for p in [*units, bad]]
    assert frame["error"].isna().tolist() == [True, True, False]
    ok = frame[frame["error"].isna()]
    assert np.all((ok["delay_s"] > 0.05) & (ok["delay_s"] < 0.35)) and set(ok["recommended"]) <= {"paper", "model"}
    assert np.all(ok["delay_low_s"] <= ok["delay_s"]) and np.all(ok["delay_s"] <= ok["delay_high_s"])
    pq = pd.read_parquet(out / "survey.parquet")
    assert list(pq["log"]) == list(frame["log"])
    md = (out / "survey.md").read_text()
    assert "Logs that could not be analysed" in md and "bad.csv" in md and "![" in md
    assert json.loads((out / "survey.json").read_text())["failed"] == 1
    assert {p: p.read_bytes() for p in before} == before  # inputs untouched
    assert (out / "survey.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_api_survey(units):
    res = tiltlog.survey([str(u) for u in units], jobs=1, methods=["tilt", "gyro", "paper"])
    frame = res.to_frame()
    assert list(frame.columns) == [*ROW_FIELDS, "out_of_family"] and len(frame) == 2
    assert res.failed == () and all(r.recommended == "paper" for r in res.rows)
    with pytest.raises(tiltlog.TiltlogError):
        tiltlog.survey([str(u) for u in units], jobs=0)


def test_survey_refuses_an_output_over_an_input(tmp_path, units):
    d = tmp_path / "d"
    d.mkdir()
    log = d / "survey.csv"  # a log named as the survey's own table, in the survey's directory
    log.write_bytes(units[0].read_bytes())
    res = run("survey", log, "-o", d, ok=False)
    assert res.exit_code == 2 and "which is the input" in res.stderr
    assert log.read_bytes() == units[0].read_bytes() and sorted(p.name for p in d.iterdir()) == ["survey.csv"]


# --------------------------------------------------------------------------------------------- slow
@pytest.fixture(scope="module")
def population(tmp_path_factory):
    """Seven units of one rig; unit 5 has twice the pure delay and unit 6 a gyro reading 0.8 of the rate."""
    d = tmp_path_factory.mktemp("population")
    paths = []
    for i in range(7):
        paths.append(write_unit(d / f"unit{i}.csv", seed=100 + i, delay_s=0.30 if i == 5 else 0.15,
                                gyro_scale=0.8 if i == 6 else 1.0))
    return paths


@pytest.mark.slow
def test_the_planted_units_are_named_and_no_other(population, tmp_path):
    res = tiltlog.survey([str(p) for p in population], jobs=2, methods=["tilt", "gyro", "paper", "model"])
    ood = res.out_of_family_logs()
    assert set(ood) == {str(population[5]), str(population[6])}, [o.describe() for o in res.outliers]
    assert "delay_s" in ood[str(population[5])]
    assert "gyro_scale" in ood[str(population[6])]


@pytest.mark.slow
def test_every_executor_gives_the_same_rows(population):
    paths = [str(p) for p in population[:4]]
    one = tiltlog.survey(paths, jobs=1, methods=["tilt", "gyro", "paper"]).to_frame().drop(columns="elapsed_s")
    two = tiltlog.survey(paths, jobs=2, methods=["tilt", "gyro", "paper"]).to_frame().drop(columns="elapsed_s")
    pd.testing.assert_frame_equal(one, two)
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        on_dask = tiltlog.survey(paths, scheduler=c.scheduler_address,
                                 methods=["tilt", "gyro", "paper"]).to_frame().drop(columns="elapsed_s")
    pd.testing.assert_frame_equal(one, on_dask)


@pytest.mark.slow
def test_a_killed_survey_resumes_with_only_the_logs_not_done(population, tmp_path):
    out = tmp_path / "s"
    paths = [str(p) for p in population[:5]]
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": os.pathsep.join(sys.path)}
    cmd = [sys.executable, "-c", "import sys; from tiltlog.cli import main; sys.argv[0] = 'tiltlog'; sys.exit(main())",
           "survey", *paths, "-o", str(out), "--jobs", "1", "--methods", "paper"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    store = out / STORE_NAME
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if store.exists() and len(store.read_text().splitlines()) >= 2:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done_before = len(Store(out).load())
    assert 2 <= done_before < 5
    res = run("survey", *paths, "-o", out, "--jobs", "1", "--methods", "paper")
    assert f"({done_before} from an earlier run)" in res.output
    assert len(Store(out).load()) == 5
    run("survey", *paths, "-o", tmp_path / "whole", "--jobs", "2", "--methods", "paper")
    whole = pd.read_csv(tmp_path / "whole" / "survey.csv").drop(columns="elapsed_s")
    pd.testing.assert_frame_equal(pd.read_csv(out / "survey.csv").drop(columns="elapsed_s"), whole)


@pytest.mark.slow
def test_check_jobs_and_scheduler_match_serial():
    exp = Path(__file__).parent.parent / "sample_logs" / "expected.json"
    logs = [exp.parent / "swing.csv", exp.parent / "fast.csv"]
    serial = run("check", "--expected", exp, *logs)
    parallel = run("check", "--expected", exp, *logs, "--jobs", "2")
    assert serial.stdout == parallel.stdout and "all within tolerance" in serial.stdout  # progress (stderr) comes as they finish
