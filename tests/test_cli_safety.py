"""Issue 11, the command half: outputs that cannot destroy inputs, a ``check`` gate that cannot be
fooled, warnings that reach the user, a batch ``report`` that goes on past a bad log, clean messages.

Every test asserts on what was printed or written.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tiltlog.messages import clean_message, name_once
from tiltlog.io.outputs import Output, OutputError, check_outputs, input_files, same_file
from tiltlog.expected import compare, read_expected
from cli_run import run

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """A 40 s simulated swing, the same with its gyro in rad/s under a deg/s header, and with a wheel joint."""
    d = tmp_path_factory.mktemp("safety")
    run("simulate", "swing", "--duration-s", "40", "--seed", "5", "-o", d / "swing.csv")
    f = pd.read_csv(d / "swing.csv")
    rad = f.copy()
    rad["gyro_dps"] = np.deg2rad(rad["gyro_dps"])
    rad.to_csv(d / "rad.csv", index=False)
    wheel = f.copy()
    wheel["wheel_deg"] = 30.0 * wheel["time_s"] + 5 * np.sin(wheel["time_s"])  # a wheel joint turning on
    wheel.to_csv(d / "joints.csv", index=False)
    return d


def _hashes(d: Path) -> dict:
    return {p.name: p.read_bytes() for p in d.iterdir() if p.is_file()}


# --------------------------------------------------------------------------------------- outputs
def test_same_file_sees_symlinks_dotdot_and_hard_links(tmp_path):
    a = tmp_path / "a.csv"
    a.write_text("x\n")
    (tmp_path / "sub").mkdir()
    os.symlink(a, tmp_path / "s.csv")
    os.link(a, tmp_path / "h.csv")
    assert same_file(tmp_path / "s.csv", a) and same_file(tmp_path / "h.csv", a)
    assert same_file(f"{tmp_path}/sub/../a.csv", a)
    assert not same_file(tmp_path / "b.csv", a)


def test_check_outputs_refuses_before_any_work(tmp_path):
    a = tmp_path / "a.csv"
    a.write_text("x\n")
    with pytest.raises(OutputError, match="is the input"):
        check_outputs([a], [Output(str(tmp_path / "sub" / ".." / "a.csv"))]) if (tmp_path / "sub").mkdir() is None else None
    with pytest.raises(OutputError, match="does not exist"):
        check_outputs([a], [Output(str(tmp_path / "missing" / "o.csv"))])
    with pytest.raises(OutputError, match="not a directory"):
        check_outputs([a], [Output(str(a / "o.csv"))])
    with pytest.raises(OutputError, match="same file"):
        check_outputs([a], [Output(str(tmp_path / "o"), "-o"), Output(str(tmp_path / "o"), "--plot")])
    check_outputs([a], [Output(str(tmp_path / "o.csv")), Output(str(tmp_path / "new" / "deeper"), is_dir=True)])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "sub"]  # the probes left nothing


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a 0555 directory (the probe sees it: not an error)")
def test_an_unwritable_directory_is_one_line_before_the_work(logs, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    try:
        res = run("report", logs / "swing.csv", "-o", ro / "rep", ok=False)
        assert res.exit_code == 2 and "cannot write in" in res.stderr and "loading" not in res.stderr
    finally:
        os.chmod(ro, 0o755)


def test_root_can_write_a_0555_directory_and_the_probe_says_so(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    try:
        if os.geteuid() == 0:
            check_outputs([], [Output(str(ro / "x.csv"))])  # honest: root can write there
        else:
            with pytest.raises(OutputError, match="cannot write"):
                check_outputs([], [Output(str(ro / "x.csv"))])
    finally:
        os.chmod(ro, 0o755)


def test_fuse_over_its_input_leaves_it_untouched(logs, tmp_path):
    log = tmp_path / "run.csv"
    shutil.copy(logs / "swing.csv", log)
    before = log.read_bytes()
    res = run("fuse", log, "--method", "cf", "-o", log, ok=False)
    assert res.exit_code == 2 and "refusing to write over an input" in res.stderr
    assert log.read_bytes() == before and sorted(os.listdir(tmp_path)) == ["run.csv"]


BAG_META = "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n  relative_file_paths:\n    - run_0.mcap\n"


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    """A rosbag2 directory: metadata.yaml and one ROS 2 MCAP storage file, as ``ros2 bag record -s mcap`` writes."""
    d = tmp_path_factory.mktemp("bagdir") / "bag"
    d.mkdir()
    run("simulate", "swing", "--duration-s", "20", "--seed", "3", "--ros2", "-o", d / "run_0.mcap")
    (d / "metadata.yaml").write_text(BAG_META)
    return d


def _tree(d: Path) -> dict:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def test_input_files_of_a_file_a_bag_and_an_sqlite_bag(tmp_path):
    log = tmp_path / "a.db3"
    log.write_bytes(b"x")
    (tmp_path / "a.db3-wal").write_bytes(b"w")
    assert input_files(log).files == (str(log), f"{log}-wal") and input_files(log).directory is None
    d = tmp_path / "sq"
    d.mkdir()  # an sqlite3 bag tiltlog cannot read: its files are protected all the same
    (d / "metadata.yaml").write_text(BAG_META.replace("mcap\n  rel", "sqlite3\n  rel").replace("run_0.mcap", "r_0.db3"))
    (d / "r_0.db3").write_bytes(b"db")
    (d / "notes.txt").write_text("n")
    got = input_files(d)
    assert got.directory == str(d) and set(got.files) == {str(d / n) for n in ("metadata.yaml", "r_0.db3", "notes.txt")}
    assert input_files(tmp_path / "missing.csv").files == (str(tmp_path / "missing.csv"),)


@pytest.mark.parametrize("args", [
    ["fuse", "{bag}", "--method", "paper", "-o", "{bag}/run_0.mcap"],     # issue 27: this replaced the recording
    ["fuse", "{bag}", "--method", "cf", "-o", "{bag}/fused.mcap"],        # a new .mcap would join the recording
    ["fuse", "{bag}", "--method", "cf", "--append", "-o", "{bag}/run_0.mcap"],
    ["identify", "{bag}", "-o", "{bag}/metadata.yaml"],
    ["identify", "{bag}", "--plot", "{bag}/run_0.mcap"],
    ["identify", "{bag}", "-o", "{out}/link.mcap"],                        # a symlink to the storage file
    ["fuse", "{bag}", "--method", "cf", "-o", "{out}/hard.mcap"],          # a hard link to it
    ["report", "{bag}", "-o", "{bag}"],
    ["report", "{bag}", "-o", "{bag}/rep"],
    ["report", "{bag}", "-o", "{out}/rep"],                                # rep/report.md links to metadata.yaml
    ["tune", "{bag}", "--methods", "cf", "-o", "{bag}/params.toml"],
    ["check", "{bag}", "--update", "--expected", "{bag}/expected.json"],
])
def test_no_output_touches_a_file_of_a_bag_directory(bag, tmp_path, args):
    (tmp_path / "rep").mkdir()
    os.symlink(bag / "metadata.yaml", tmp_path / "rep" / "report.md")
    os.symlink(bag / "run_0.mcap", tmp_path / "link.mcap")
    os.link(bag / "run_0.mcap", tmp_path / "hard.mcap")
    before = _tree(bag)
    res = run(*[a.format(bag=bag, out=tmp_path) for a in args], ok=False)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.exit_code == 2 and len(lines) == 1, res.stderr
    assert "refusing to write" in lines[0] or "which is" in lines[0], lines[0]
    assert "loading" not in res.stderr and "identif" not in res.stdout   # refused before any work
    assert _tree(bag) == before


def test_an_output_beside_a_bag_is_written(bag, tmp_path):
    before = _tree(bag)
    run("fuse", bag, "--method", "cf", "--delay", "30", "-o", tmp_path / "fused.csv")
    assert (tmp_path / "fused.csv").stat().st_size > 0 and _tree(bag) == before


# --------------------------------------------------------------------------------------- numeric options
@pytest.mark.parametrize("args, option", [
    (["fuse", "--rate", "0"], "--rate"), (["fuse", "--rate", "inf"], "--rate"), (["fuse", "--beta", "-1"], "--beta"),
    (["fuse", "--A1", "nan"], "--A1"), (["fuse", "--q-bias", "-1e-9"], "--q-bias"),
    (["fuse", "--gyro-lag", "-0.1"], "--gyro-lag"), (["fuse", "--gyro-range", "0"], "--gyro-range"),
    (["fuse", "--skip", "nan"], "--skip"), (["fuse", "--method", "cf", "--delay", "1000000"], "--delay"),
    (["fuse", "--method", "model", "--gyro-lag", "1e4"], "--gyro-lag"), (["tune", "-o", "x.toml", "--skip", "-2"], "--skip"),
])
def test_every_numeric_option_is_checked_with_a_one_line_error(logs, args, option):
    cmd, *rest = args
    res = run(cmd, logs / "swing.csv", *rest, ok=False)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.exit_code == 2 and len(lines) == 1 and option in lines[0], res.stderr


def test_inf_is_accepted_where_it_means_something(logs):
    res = run("fuse", logs / "swing.csv", "--method", "mkf", "--A2", "inf", "--gyro-range", "inf", "--delay", "30")
    assert "A2_deg2=inf" in res.stdout


# --------------------------------------------------------------------------------------- warnings
def test_fuse_refuses_a_failed_gyro_unit_check_naming_the_fix_and_force_runs_it(logs, tmp_path):
    for extra in (["--delay", "30", "--method", "cf"], ["--method", "paper"]):  # without and with identification
        res = run("fuse", logs / "rad.csv", *extra, "-o", tmp_path / "est.csv", ok=False)
        assert res.exit_code == 2 and not (tmp_path / "est.csv").exists()
        line, = res.stderr.splitlines()
        assert line.startswith("tiltlog: error: ") and "--unit gyro=rad/s" in line and "--force" in line
        assert line.count("rad.csv") == 1 and "Traceback" not in res.output
        res = run("fuse", logs / "rad.csv", *extra, "--force")
        hits = [ln for ln in res.stderr.splitlines() if "--unit gyro=rad/s" in ln]
        assert len(hits) == 1 and hits[0].startswith("tiltlog: warning: ") and hits[0].count("rad.csv") == 1


def test_report_recommends_nothing_while_the_unit_check_fails(logs, tmp_path):
    res = run("report", logs / "rad.csv", "-o", tmp_path / "rep")
    assert "--unit gyro=rad/s" in res.stderr and "nothing recommended" in res.stdout
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "### Recommendation: none" in md and "gyro unit check fails" in md
    m = json.loads((tmp_path / "rep" / "metrics.json").read_text())["logs"][0]
    assert m["recommended"] == "" and "--unit gyro=rad/s" in m["recommended_reason"]


def test_messages_name_the_file_once_without_library_reprs():
    assert clean_message("ratio np.float64(29.99) at np.int64(3), np.True_") == "ratio 29.99 at 3, True"
    assert name_once("inf.csv", "inf.csv: 3 values dropped") == "inf.csv: 3 values dropped"
    assert name_once("d/inf.csv", "inf.csv: x") == "inf.csv: x"
    assert name_once("inf.csv", "log too short") == "inf.csv: log too short"


def test_an_error_without_a_file_name_gets_one(tmp_path):
    p = tmp_path / "back.csv"
    t = np.arange(400) / 100
    pd.DataFrame({"time_s": t[::-1], "tilt_deg": t, "gyro_dps": t}).to_csv(p, index=False)
    res = run("info", p, ok=False)
    assert res.exit_code == 2 and res.stderr.count("back.csv") == 1 and str(p) in res.stderr


# --------------------------------------------------------------------------------------- batch report
@pytest.mark.slow
def test_batch_report_goes_on_past_a_bad_log_and_drops_stale_files(logs, tmp_path):
    out = tmp_path / "rep"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")  # the user's own file: never touched
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,tilt_deg,gyro_dps\n")
    # an older report of two logs (format without "files"): its figures are prefixed by the logs' names
    (out / "metrics.json").write_text(json.dumps({"logs": [{"log": "old_a.csv"}, {"log": "old_b.csv"}]}))
    for name in ("old_a.csv_delay.png", "old_b.csv_errors.png", "report.md"):
        (out / name).write_bytes(b"old")
    res = run("report", logs / "swing.csv", bad, "-o", out, ok=False)
    assert res.exit_code == 2 and "1 of 2 logs could not be reported" in res.stderr
    assert "recommended" in res.stdout
    names = sorted(os.listdir(out))
    assert "notes.txt" in names and not [n for n in names if n.startswith("old_")]
    assert (out / "notes.txt").read_text() == "mine\n"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["failed"] == [{"log": str(bad), "error": "header only, no data rows (line 1 is the header)"}]
    assert sorted(metrics["files"]) == sorted(n for n in names if n != "notes.txt")
    md = (out / "report.md").read_text()
    assert "## Logs not reported" in md and f"`{bad}`: header only" in md
    # a second run of another set removes what the first wrote and this one does not
    res = run("report", logs / "swing.csv", logs / "rad.csv", "-o", out)
    names2 = set(os.listdir(out))
    assert "delay.png" not in names2 and "swing.csv_delay.png" in names2 and "notes.txt" in names2


def test_a_report_whose_only_log_fails_writes_nothing(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("")
    res = run("report", bad, "-o", tmp_path / "rep", ok=False)
    assert res.exit_code == 2 and res.stderr.count("tiltlog: error:") == 1 and "warning" not in res.stderr
    assert not (tmp_path / "rep").exists() or not os.listdir(tmp_path / "rep")


# --------------------------------------------------------------------------------------- check
def _check(exp, *args, ok=True):
    return run("check", *args, "--expected", exp, ok=ok)


@pytest.mark.slow
def test_check_records_channel_options_and_the_identification(logs, tmp_path):
    d = tmp_path
    shutil.copy(logs / "rad.csv", d / "rad.csv")
    exp = d / "expected.json"
    # the mislabelled gyro is refused, nothing written
    res = _check(exp, d / "rad.csv", "--update", ok=False)
    assert res.exit_code == 2 and "not recording" in res.stderr and "--unit gyro=rad/s" in res.stderr
    assert not exp.exists()
    # read in its unit, it is recorded with the option
    _check(exp, d / "rad.csv", "--update", "--unit", "gyro=rad/s")
    entry = json.loads(exp.read_text())["logs"]["rad.csv"]
    assert entry["channels"]["unit"] == {"gyro": "rad/s"}
    ident = entry["identified"]
    assert set(ident) == {"delay_s", "group_delay_s", "bandwidth_hz", "family"} and ident["delay_s"] > 0
    # check reads the options back; the same options pass, other options are refused
    res = _check(exp)
    assert "all within tolerance" in res.stdout and "not gated" not in res.stdout
    assert _check(exp, d / "rad.csv", "--unit", "gyro=rad/s").exit_code == 0
    res = _check(exp, d / "rad.csv", "--unit", "gyro=deg/s", ok=False)
    assert res.exit_code == 2 and "differ from the recorded" in res.stderr
    # the identification is gated both ways, and the family exactly
    data = json.loads(exp.read_text())
    data["logs"]["rad.csv"]["identified"]["delay_s"] = ident["delay_s"] - 0.05  # fresh is now *longer*
    data["logs"]["rad.csv"]["identified"]["family"] = "second_order" if ident["family"] != "second_order" else "first_order"
    exp.write_text(json.dumps(data))
    res = _check(exp, ok=False)
    assert res.exit_code == 1
    assert "identified delay_s" in res.stdout and "identified model family" in res.stdout
    assert "identified group_delay_s" not in res.stdout


def test_check_update_refuses_the_wrong_joint(logs, tmp_path):
    shutil.copy(logs / "joints.csv", tmp_path / "joints.csv")
    exp = tmp_path / "expected.json"
    res = _check(exp, tmp_path / "joints.csv", "--update", "--map", "encoder=wheel_deg", ok=False)
    assert res.exit_code == 2 and "not recording" in res.stderr and "do not describe one rig" in res.stderr
    assert not exp.exists()


def test_an_old_expected_file_still_loads_and_gates_the_errors(tmp_path):
    old = {"tolerance": {"rel": 0.05, "abs_deg": 0.02},
           "logs": {"a.csv": {"skip_s": 2.0, "params": None, "methods": {"cf": {"rms_deg": 1.0, "max_deg": 2.0}}}}}
    p = tmp_path / "e.json"
    p.write_text(json.dumps(old))
    data = read_expected(p)
    assert data["logs"]["a.csv"]["channels"] == {"map": {}, "unit": {}, "rate_hz": None, "time_source": None}
    r = compare(data, {"a.csv": {"cf": {"rms_deg": 1.2, "max_deg": 2.0}}}, {"a.csv": {"delay_s": 9.0}})
    assert [f.metric for f in r.regressions] == ["rms_deg"]  # no identified expectations: none gated


def test_bandwidth_unknown_on_both_sides_passes_and_on_one_side_fails():
    data = {"logs": {"a.csv": {"methods": {}, "identified": {"bandwidth_hz": None, "family": "none"}}}}
    ok = compare(data, {"a.csv": {}}, {"a.csv": {"bandwidth_hz": None, "family": "none"}})
    bad = compare(data, {"a.csv": {}}, {"a.csv": {"bandwidth_hz": 0.7, "family": "none"}})
    assert ok.ok and not bad.ok and math.isclose(len(bad.regressions), 1)


def test_check_update_will_not_write_the_expected_file_over_a_log(logs, tmp_path):
    shutil.copy(logs / "swing.csv", tmp_path / "swing.csv")
    before = (tmp_path / "swing.csv").read_bytes()
    exp = tmp_path / "swing.csv"
    res = run("check", tmp_path / "swing.csv", "--expected", exp, "--update", ok=False)
    assert res.exit_code == 2 and (tmp_path / "swing.csv").read_bytes() == before


# --------------------------------------------------------------------------------------- issue 27: small things
def test_a_doubled_sign_is_no_unit(logs):
    res = run("info", logs / "swing.csv", "--unit", "gyro=--deg/s", ok=False)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.exit_code == 2 and len(lines) == 1 and "unknown unit '--deg/s'" in lines[0]


def _full_disk(monkeypatch):
    """Every fsync fails as on a full disk (ENOSPC, no file named: what the kernel gives)."""
    import errno

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)


def test_a_full_disk_names_the_file_and_export_leaves_no_directory(tmp_path, monkeypatch):
    run("identify", SAMPLES / "swing.csv", "-o", tmp_path / "p.toml")
    _full_disk(monkeypatch)
    res = run("export", "--params", tmp_path / "p.toml", "-o", tmp_path / "new" / "c", ok=False)
    assert res.exit_code == 2 and f"{tmp_path / 'new' / 'c' / 'tiltlog_filter.h'}: no space left on device" in res.stderr
    assert sorted(os.listdir(tmp_path)) == ["p.toml"]
    res = run("fuse", SAMPLES / "swing.csv", "--method", "cf", "--delay", "30", "-o", tmp_path / "f.csv", ok=False)
    assert res.exit_code == 2 and f"{tmp_path / 'f.csv'}: no space left on device" in res.stderr
    assert sorted(os.listdir(tmp_path)) == ["p.toml"]


@pytest.mark.slow
def test_a_full_disk_mid_report_names_the_report_file_and_changes_nothing(logs, tmp_path, monkeypatch):
    out = tmp_path / "rep"
    run("report", logs / "swing.csv", "-o", out)
    before = _hashes(out)
    monkeypatch.setenv("TILTLOG_SERIAL", "1")
    _full_disk(monkeypatch)
    res = run("report", logs / "swing.csv", "-o", out, ok=False)
    assert res.exit_code == 2 and f"{out}/" in res.stderr and "no space left on device" in res.stderr
    assert ".tiltlog-new" not in res.stderr
    assert _hashes(out) == before and sorted(os.listdir(tmp_path)) == ["rep"]
