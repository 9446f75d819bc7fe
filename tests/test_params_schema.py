"""Params values range-checked on reading (issue 27): every value of a params file has a type, is finite
and lies in a physical range (:mod:`tiltlog.io.params_schema`); a bad one is one line naming the file,
the table, the key and the range, exit 2 -- never exit 3 and never exit 0 with garbage. The CLI's
options of the same quantities take the same ranges.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import shutil
from pathlib import Path

import pytest

from cli_run import run
from params_good import GOOD
from toml_any import dumps

from tiltlog.errors import ParamsError
from tiltlog.io.params_file import read_params, write_params
from tiltlog.io.params_schema import IDENTIFIED, METHOD, MODEL, MODEL_KINDS, Field, check_identified
from tiltlog.paramset import NOTE_KEYS, TABLE_KEYS, ParamSet, _PER_SAMPLE
from tiltlog.sysid.identification import Identified
from tiltlog.sysid.model import MODEL_KINDS as SYSID_KINDS

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"
LOG = SAMPLES / "swing.csv"

def _mutated(path: tuple[str, ...], value) -> dict:
    t = copy.deepcopy(GOOD)
    d = t
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value
    return t


def _write(tmp_path: Path, tables: dict) -> Path:
    p = tmp_path / "p.toml"
    p.write_text(dumps(tables))
    return p


def _one_error_line(res) -> str:
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("tiltlog: error:")]
    assert res.exit_code == 2 and len(lines) == 1, (res.exit_code, res.stderr)
    assert "internal error" not in res.stderr and "Traceback" not in res.stderr
    return lines[0]


def test_the_good_file_reads_and_fuses(tmp_path):
    p = _write(tmp_path, GOOD)
    ps = ParamSet.from_tables(read_params(p), source=str(p))
    assert ps.identified.gyro_lag_s == pytest.approx(0.009451750617722266)
    res = run("fuse", LOG, "--params", p, "--method", "model", "--json")
    assert '"rms_deg": null' not in res.stdout


# Every case of issue 27's "Why" list (exit 3 or exit 0 with garbage before), and its neighbours.
CASES = [
    (("identified", "delay_s"), math.inf, "[identified] delay_s = inf"),
    (("identified", "model", "delay_s"), math.inf, "[identified.model] delay_s = inf"),
    (("cf", "delay_s"), math.inf, "[cf] delay_s = inf"),
    (("identified", "model", "window_s"), 1e300, "[identified.model] window_s = 1e+300"),
    (("identified", "model", "accel_s2"), math.inf, "[identified.model] accel_s2 = inf"),
    (("identified", "model", "accel_s2"), 1e300, "[identified.model] accel_s2 = 1e+300"),
    (("identified", "gyro_lag_s"), math.inf, "[identified] gyro_lag_s = inf"),
    (("identified", "gyro_lag_s"), 1e300, "[identified] gyro_lag_s = 1e+300"),
    (("model", "gyro_lag_s"), 1e300, "[model] gyro_lag_s = 1e+300"),
    (("model", "gyro_lag_s"), math.inf, "[model] gyro_lag_s = inf"),
    (("identified", "excited_band_hz"), [math.nan, math.nan], "[identified] excited_band_hz = [nan, nan]"),
    (("identified", "excited_band_hz"), -1.0, "[identified] excited_band_hz = -1"),
    (("identified", "excited_band_hz"), [2.0, 1.0], "low <= high"),
    (("cf", "delay_s"), ["a", "b"], "[cf] delay_s = ['a', 'b']"),
    (("identified", "model", "delay_s"), ["a", "b"], "[identified.model] delay_s = ['a', 'b']"),
    (("identified", "quality"), "high", "[identified] quality = 'high'"),
    (("identified", "gyro_bias_dps"), [1.0, 2.0], "[identified] gyro_bias_dps = [1.0, 2.0]"),
    (("identified", "gyro_scale"), math.nan, "[identified] gyro_scale = nan"),
    (("identified", "gyro_saturation_dps"), 1e-300, "[identified] gyro_saturation_dps = 1e-300"),
    (("identified", "sample_rate_hz"), "100", "[identified] sample_rate_hz = '100'"),
    (("identified", "gyro_sign_ok"), 1.0, "[identified] gyro_sign_ok = 1"),
    (("identified", "n_logs"), 1.5, "whole number"),
    (("identified", "intervals", "delay_s"), [0.3, 0.2], "[identified.intervals] delay_s"),
    (("identified", "intervals", "delay_s"), "wide", "[identified.intervals] delay_s = 'wide'"),
    (("identified", "model", "kind"), "third_order", "[identified.model] kind = 'third_order'"),
    (("model", "gyro_scale"), 1e-300, "[model] gyro_scale = 1e-300"),
    (("model", "gyro_range_dps"), 1e-300, "[model] gyro_range_dps = 1e-300"),
    (("model", "A1_deg2"), True, "[model] A1_deg2 = true"),
    (("model", "at_bound"), 3.0, "[model] at_bound = 3"),
    (("cf", "beta_rad_s"), -math.inf, "[cf] beta_rad_s = -inf"),
]


@pytest.mark.parametrize("path,value,said", CASES, ids=[f"{'.'.join(c[0])}={c[1]!r}" for c in CASES])
def test_a_bad_value_is_one_line_naming_file_table_and_key(tmp_path, path, value, said):
    p = _write(tmp_path, _mutated(path, value))
    before = p.read_bytes()
    method = path[0] if path[0] in ("cf", "model") else "model"
    line = _one_error_line(run("fuse", LOG, "--params", p, "--method", method, ok=False))
    assert str(p) in line and said in line, line
    assert p.read_bytes() == before
    with pytest.raises(ParamsError, match="must be"):  # the API reads the same way
        read_params(p)


@pytest.mark.parametrize("command", ["report", "check", "tune", "export"])
def test_every_command_that_reads_params_refuses_a_bad_value(tmp_path, command):
    p = _write(tmp_path, _mutated(("identified", "model", "window_s"), 1e300))
    if command == "check":  # check reads the params file its expected.json names
        shutil.copy(LOG, tmp_path / "swing.csv")
        (tmp_path / "e.json").write_text(json.dumps({"logs": {"swing.csv": {"params": "p.toml", "methods": {}}}}))
    before = {x.name: x.read_bytes() for x in tmp_path.iterdir()}
    args = {"report": ["report", LOG, "--params", p, "-o", tmp_path / "rep"],
            "check": ["check", "--expected", tmp_path / "e.json"],
            "tune": ["tune", LOG, "--params", p, "--methods", "cf", "-o", tmp_path / "t.toml"],
            "export": ["export", "--params", p, "--method", "cf", "-o", tmp_path / "c"]}[command]
    line = _one_error_line(run(*args, ok=False))
    assert "[identified.model] window_s = 1e+300" in line and "0 to 60 s" in line, line
    assert {x.name: x.read_bytes() for x in tmp_path.iterdir()} == before  # nothing written, nothing changed


def test_the_message_says_the_physical_range():
    with pytest.raises(ParamsError) as exc:
        check_identified({"gyro_lag_s": 1e300}, "f.toml")
    assert str(exc.value) == "f.toml: [identified] gyro_lag_s = 1e+300: must be 0 to 1 s (a gyro's own first-order lag)"


def test_identify_json_objects_read_back_with_their_unknowns():
    """``identify --json`` writes None for what it does not know; that reads back (as unknown)."""
    d = {**GOOD["identified"], "bandwidth_hz": None, "gyro_lag_s": None, "warnings": ["w"],
         "intervals": {"delay_s": [None, 0.3]}, "family_held_out_sse_deg2": {"first_order": 1.0, "none": None}}
    ident = Identified.from_table(d)
    assert ident.gyro_lag_s == 0.0


def test_identified_from_table_names_where_it_came_from():
    with pytest.raises(ParamsError, match=r"^run\.json: \[identified\] quality = nan"):
        Identified.from_table({**GOOD["identified"], "quality": math.nan}, "run.json")


def test_what_tiltlog_writes_it_reads(tmp_path):
    """write_params -> read_params of every table tune writes: the schema accepts tiltlog's own files."""
    ps = ParamSet.from_tables(GOOD, source="good")
    p = tmp_path / "again.toml"
    write_params(p, ps.to_tables())
    again = ParamSet.from_tables(read_params(p), source=str(p))
    assert again.methods == ps.methods and again.identified.sensor == ps.identified.sensor


def test_the_schema_knows_every_key_tiltlog_writes():
    assert set(MODEL_KINDS) == set(SYSID_KINDS)
    assert set(METHOD) == set(TABLE_KEYS) | set(_PER_SAMPLE) | set(NOTE_KEYS)
    assert {"kind", "delay_s", "tau_s", "window_s", "f0_hz", "zeta", "accel_s2"} == set(MODEL)
    from tiltlog.io import load_log
    from tiltlog.sysid.identify import identify

    written = identify(load_log(LOG)).to_dict()
    assert set(written) <= set(IDENTIFIED) | {"model", "intervals"}, set(written) - set(IDENTIFIED)
    check_identified(written, "identify")


def test_field_range_words():
    assert Field("number", 0.0, 60.0, unit="s").range_text() == "0 to 60 s"
    assert Field("number", 0.0, 1e5, open_low=True, unit="rad/s").range_text() == "above 0 up to 100000 rad/s"
    assert Field("number", 1.0, 1e6, inf_ok=True, unit="deg/s").range_text() == "1 to 1e+06 deg/s, or inf"
    assert Field("number").range_text() == "finite"


# Options of the same quantities: the same ranges, one line.
OPTIONS = [
    ("--gyro-range", "1e-300", "1 to 1e+06 deg/s, or inf"),
    ("--gyro-scale", "1e-300", "0.01 to 100"),
    ("--gyro-scale", "1e300", "0.01 to 100"),
    ("--gyro-lag", "1e300", "0 to 1 s"),
    ("--gyro-lag", "inf", "0 to 1 s"),
    ("--beta", "1e300", "up to 100000 rad/s"),
    ("--A1", "0", "above 0"),
    ("--A2", "-inf", "or inf"),
    ("--q-angle", "nan", "not nan"),
    ("--q-bias", "1e300", "0 to 10000"),
]


@pytest.mark.parametrize("option,value,said", OPTIONS, ids=[f"{o} {v}" for o, v, _ in OPTIONS])
def test_an_absurd_option_value_is_refused_with_its_range(option, value, said):
    line = _one_error_line(run("fuse", LOG, "--method", "model", option, value, ok=False))
    assert option in line and said in line, line


def test_options_at_the_ends_of_their_range_run():
    res = run("fuse", LOG, "--method", "model", "--gyro-range", "inf", "--gyro-scale", "0.9", "--gyro-lag", "0.01",
              "--json")
    assert '"rms_deg": null' not in res.stdout


def test_method_fields_match_filter_params():
    from tiltlog.filters import FilterParams

    names = {f.name for f in dataclasses.fields(FilterParams)}
    assert names - set(_PER_SAMPLE) <= set(METHOD)
