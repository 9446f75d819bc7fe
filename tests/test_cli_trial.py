"""The new-user trial: malformed and awkward inputs through the whole CLI.

Every case asserts: no traceback, no exit 3 (``internal error``), every input byte-for-byte
unchanged, no partial output (a failed command leaves no output file, no temp file), no Python /
numpy warning raised on the way (``RuntimeWarning: overflow ...``), each warning line printed once,
and the exit status and message it should give. The readers' inputs (Excel and European CSV, a unit
row, a wall-clock time column, rosbag2 directories, JointState joints by name, PlotJuggler paths)
and channels that carry no signal or absurd values are among them. ``python tests/test_cli_trial.py`` prints the table of
what each case gave (the one in the report of issue 11).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from tiltlog.cli import cli

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"


@dataclass(frozen=True)
class Case:
    """One trial: ``setup(dir)`` makes the inputs and returns the arguments."""

    name: str
    setup: Callable[[Path], list]
    exit_codes: tuple[int, ...] = (2,)
    message: str = ""  # a piece of the stderr expected (case-insensitive)
    outputs: tuple[str, ...] = ()  # relative paths that must not appear when the command fails
    partial_ok: bool = False  # a batch whose good logs are reported although it fails
    extra: Callable[[Path, object], None] | None = field(default=None)


def _base(d: Path) -> Path:
    """A 35 s simulated swing (just long enough to identify) beside the case's other files."""
    src = _BASE_LOG[0]
    dst = d / "run.csv"
    shutil.copy(src, dst)
    return dst


_BASE_LOG: list[Path] = []


def _csv(d: Path, name: str, frame: pd.DataFrame) -> Path:
    p = d / name
    frame.to_csv(p, index=False)
    return p


def _swing_frame(n: int = 3500, rate: float = 100.0) -> pd.DataFrame:
    t = np.arange(n) / rate
    th = 20 * np.sin(2 * np.pi * 0.4 * t)
    rng = np.random.default_rng(7)
    return pd.DataFrame({"time_s": t, "tilt_deg": np.roll(th, 30) + rng.normal(0, 0.1, n),
                         "gyro_dps": 20 * 2 * np.pi * 0.4 * np.cos(2 * np.pi * 0.4 * t), "encoder_deg": th})


def _text(d, name, content, binary=False):
    p = d / name
    (p.write_bytes if binary else p.write_text)(content)
    return p


def _readonly_dir(d: Path) -> Path:
    ro = d / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    return ro


def _truncated_mcap(d: Path) -> Path:
    data = (SAMPLES / "swing.mcap").read_bytes()
    return _text(d, "cut.mcap", data[: len(data) // 3], binary=True)


def _nan_gyro(d):
    f = _swing_frame()
    f["gyro_dps"] = np.nan
    return _csv(d, "nan.csv", f)


def _inf_tilt(d):
    f = _swing_frame()
    f.loc[100:120, "tilt_deg"] = np.inf
    return _csv(d, "inf.csv", f)


def _dup_times(d):
    f = _swing_frame()
    f.loc[200:260, "time_s"] = f.loc[200, "time_s"]
    return _csv(d, "dup.csv", f)


def _backward(d):
    f = _swing_frame()
    f["time_s"] = f["time_s"].to_numpy()[::-1]
    return _csv(d, "back.csv", f)


def _constant_gyro(d):
    f = _swing_frame()
    f["gyro_dps"] = 0.0
    return _csv(d, "zero_gyro.csv", f)


def _run_frame(d: Path) -> pd.DataFrame:
    return pd.read_csv(_base(d))


def _excel_csv(d):
    """As Excel saves it: byte-order mark, CRLF line ends."""
    body = _run_frame(d).to_csv(index=False, lineterminator="\r\n")
    return _text(d, "excel.csv", b"\xef\xbb\xbf" + body.encode(), binary=True)


def _comma_csv(d):
    """A European export: ';' between fields, decimal commas."""
    return _text(d, "eu.csv", _run_frame(d).to_csv(index=False, sep=";", decimal=","))


def _unit_row_csv(d):
    f = _run_frame(d).rename(columns={"time_s": "time", "tilt_deg": "tilt", "gyro_dps": "gyro",
                                      "encoder_deg": "encoder", "truth_deg": "truth"})
    f["gyro"] = np.deg2rad(f["gyro"])
    lines = f.to_csv(index=False).splitlines()
    return _text(d, "units.csv", "\n".join([lines[0], "s,deg,rad/s,deg,deg", *lines[1:]]) + "\n")


def _shifted(d):
    f = _run_frame(d)
    f["time_s"] = f["time_s"] + 1.7e9  # wall-clock seconds, as time.time() writes them
    return _csv(d, "wall.csv", f)


def _same_identification(d: Path, res) -> None:
    """The shifted clock identifies exactly as the one starting at 0 (issue 11, item 1)."""
    a = json.loads(res.stdout)
    b = json.loads(CliRunner().invoke(cli, ["identify", str(d / "run.csv"), "--json"]).stdout)
    for key in ("delay_s", "group_delay_s", "bandwidth_hz"):
        x, y = a[key], b[key]
        assert abs(x - y) <= 1e-9 * max(1.0, abs(y)), (key, x, y)


def _with_frame(name, **cols):
    def make(d):
        return _csv(d, name, _run_frame(d).assign(**cols))
    return make


def _spikes(d):
    f = _run_frame(d)
    f.loc[f.index % 500 == 7, "gyro_dps"] = 1e308  # 7 corrupt cells
    return _csv(d, "spikes.csv", f)


def _bag_dir(d):
    """A rosbag2 directory: metadata.yaml and its .mcap."""
    bag = d / "rosbag2_2026_12_15-01_00_00"
    bag.mkdir()
    shutil.copy(SAMPLES / "swing.mcap", bag / "rosbag2_2026_12_15-01_00_00_0.mcap")
    (bag / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n  relative_file_paths:\n"
        "    - rosbag2_2026_12_15-01_00_00_0.mcap\n")
    return bag


def _mcap(d):
    p = d / "swing.mcap"
    shutil.copy(SAMPLES / "swing.mcap", p)
    return p


def _check_decimal(d):
    return ["check", _comma_csv(d), "--expected", d / "e.json", "--update", "--decimal", ","]


def _assert_decimal_recorded(d: Path, res) -> None:
    entry = json.loads((d / "e.json").read_text())["logs"]["eu.csv"]
    assert entry["channels"]["decimal"] == ","
    again = CliRunner().invoke(cli, ["check", "--expected", str(d / "e.json")])  # replayed: passes as recorded
    assert again.exit_code == 0 and "all within tolerance" in again.stdout, again.stderr
    entry["channels"]["decimal"] = "."
    (d / "e2.json").write_text(json.dumps({"logs": {"eu.csv": entry}}))
    wrong = CliRunner().invoke(cli, ["check", "--expected", str(d / "e2.json")])  # the recorded mark is used
    assert wrong.exit_code == 2 and "is not a number" in wrong.stderr, wrong.stderr


def _no_empty_field_list(d: Path, res) -> None:
    assert not res.stderr.rstrip().endswith(("fields are", "fields are none")), res.stderr


def _expected_file(d):
    log = _base(d)
    exp = d / "expected.json"
    exp.write_text(json.dumps({"logs": {"run.csv": {"skip_s": 2.0, "params": None,
                                                    "methods": {"tilt": {"rms_deg": 1.0, "max_deg": 2.0}}}}}))
    return log, exp


def _links(d, kind):
    log = _base(d)
    link = d / "link.csv"
    (os.symlink if kind == "sym" else os.link)(log, link)
    return ["fuse", log, "--method", "cf", "--delay", "30", "-o", link]


def _time_cell(cell: str, row: int, name: str = "time_s"):
    """The base log with one time cell replaced (data row ``row``, 0-based; -1 the last)."""
    def make(d):
        lines = _base(d).read_text().splitlines()
        i = row + 1 if row >= 0 else len(lines) + row
        cells = lines[i].split(",")
        cells[0] = cell
        lines[i] = ",".join(cells)
        if name != "time_s":
            lines[0] = lines[0].replace("time_s", name, 1)
        return _text(d, "cell.csv", "\n".join(lines) + "\n")
    return make


def _times_scaled(factor: float, rows: int | None = None, origin: int = 0, name: str = "time_s"):
    """The base log's times written as ``origin + round(t * factor)`` integers (ns in a time_s column)."""
    def make(d):
        f = _run_frame(d).iloc[:rows].copy()
        f["time_s"] = origin + np.round(f["time_s"].to_numpy() * factor).astype(np.int64)
        return _csv(d, "scaled.csv", f.rename(columns={"time_s": name}))
    return make


# Issue 27: time cells that ended in exit 3 (OverflowError, ZeroDivisionError, LinAlgError) or a wrong word.
TIME_CELLS = [
    Case("time cell 99999999999999999999", lambda d: ["identify", _time_cell("99999999999999999999", 400)(d)],
         exit_codes=(0,), message="1 row(s) whose time is not a clock reading dropped (inf or beyond +-9.22e+09 s; "
                                  "first at line 402: 1e+20)"),
    Case("time cell inf (first row)", lambda d: ["fuse", _time_cell("inf", 0)(d), "--method", "tilt"], exit_codes=(0,),
         message="1 row(s) whose time is not a clock reading dropped", extra=lambda d, res: _not_backwards(res)),
    Case("time cell inf (middle)", lambda d: ["identify", _time_cell("inf", 1000)(d)], exit_codes=(0,),
         message="whose time is not a clock reading dropped", extra=lambda d, res: _not_backwards(res)),
    Case("time cell 1e308 (last row)", lambda d: ["report", _time_cell("1e308", -1)(d), "-o", d / "rep"],
         exit_codes=(0,), message="first at line 3501: 1e+308", partial_ok=True),
    Case("time cell of 1,000,000 digits (first row)", lambda d: ["info", _time_cell("9" * 1_000_000, 0)(d)],
         message="not a log line", extra=lambda d, res: _short_message(res)),
    Case("time cell of 1,000,000 digits (middle)", lambda d: ["fuse", _time_cell("9" * 1_000_000, 1500)(d),
                                                              "--method", "cf", "--delay", "30"],
         exit_codes=(0,), message="not a clock reading dropped", extra=lambda d, res: _short_message(res)),
    Case("time cell 1e7 s at the end (a grid of 1e9 samples)", lambda d: ["info", _time_cell("1e7", -1)(d)],
         message="mostly gaps"),
    Case("time cell jumping ahead", lambda d: ["fuse", _time_cell("1e5", 700)(d), "--method", "tilt"], exit_codes=(0,),
         message="jumps ahead of the samples after it", extra=lambda d, res: _not_backwards(res)),
    Case("epoch nanoseconds in a time_s column", lambda d: ["identify", _times_scaled(1e9, origin=1_700_000_000 * 10**9)(d)],
         message="not a clock in s"),
    Case("nanoseconds from 0 in a time_s column", lambda d: ["report", _times_scaled(1e9)(d), "-o", d / "rep"],
         message="--unit time=", outputs=("rep",)),
    Case("nanoseconds from 0 in a time_s column (9 s)", lambda d: ["fuse", _times_scaled(1e9, rows=900)(d),
                                                                   "--method", "kf"],
         message="no tilt rig logs below 1 Hz"),
    Case("milliseconds in a time_s column", lambda d: ["report", _times_scaled(1e3)(d), "-o", d / "rep"],
         message="--unit time=ms"),
    Case("--rate 1e-300", lambda d: ["info", _base(d), "--rate", "1e-300"], message="--rate"),
]


# Issue 27: simulate options that ended in exit 3 (overflow, ZeroDivisionError, a 1e300-sample array) or a hang.
SIMULATE_OPTIONS = [
    Case(f"simulate {opt} {value}", (lambda o, v: lambda d: ["simulate", "swing", "--duration-s", "12", o, v, "-o",
                                                             d / "s.csv"])(opt, value),
         message=said, outputs=("s.csv",))
    for opt, value, said in [
        ("--pendulum-damping-per-s", "1e300", "pendulum_damping_per_s must be 0 to 10 /s"),
        ("--duration-s", "1e300", "duration_s must be 0 to 14400 s"),
        ("--sim-rate-hz", "1e300", "sim_rate_hz must be 0 to 1e+06 Hz"),
        ("--gyro-bandwidth-hz", "1e-300", "gyro_bandwidth_hz must be 0.01 to 10000 Hz"),
        ("--pendulum-length-m", "1e-300", "pendulum_length_m must be 0.01 to 100 m"),
        ("--tilt-window-s", "1e300", "tilt_window_s must be 0 to 60 s"),
        ("--tilt-delay-s", "1e300", "tilt_delay_s must be 0 to 60 s"),
    ]
] + [Case("simulate --gyro-noise-dps -0", lambda d: ["simulate", "swing", "--duration-s", "12", "--gyro-noise-dps",
                                                     "-0", "-o", d / "s.csv"], exit_codes=(0,))]


def _not_backwards(res) -> None:
    assert "goes backwards" not in res.stderr + res.stdout, res.stderr


def _short_message(res) -> None:
    assert max(len(ln) for ln in (res.stderr + res.stdout).splitlines()) < 400, "a cell printed in full"


CASES = [
    Case("empty file", lambda d: ["info", _text(d, "empty.csv", "")], message="empty"),
    Case("header-only CSV", lambda d: ["fuse", _text(d, "h.csv", "time_s,tilt_deg,gyro_dps\n"), "-o", d / "e.csv"],
         message="header", outputs=("e.csv",)),
    Case("binary junk .csv", lambda d: ["info", _text(d, "junk.csv", bytes(range(256)) * 40, binary=True)]),
    Case("binary junk .mcap", lambda d: ["identify", _text(d, "junk.mcap", b"\x00\xffjunk" * 500, binary=True)],
         message="mcap"),
    Case("all-NaN gyro column", lambda d: ["fuse", _nan_gyro(d), "--method", "cf", "-o", d / "e.csv"],
         message="gyro", outputs=("e.csv",)),
    Case("inf in the tilt column", lambda d: ["info", _inf_tilt(d)], exit_codes=(0, 2)),
    Case("duplicate timestamps", lambda d: ["info", _dup_times(d)], exit_codes=(0, 2)),
    Case("time runs backwards", lambda d: ["info", _backward(d)], message="back"),
    Case("all-zero gyro", lambda d: ["identify", _constant_gyro(d)], message="gyro is 0 deg/s in all"),
    Case("--rate 0", lambda d: ["fuse", _base(d), "--rate", "0"], message="--rate"),
    Case("--rate -5", lambda d: ["info", _base(d), "--rate", "-5"], message="--rate"),
    Case("--rate nan", lambda d: ["info", _base(d), "--rate", "nan"], message="--rate"),
    Case("--rate 1e9", lambda d: ["info", _base(d), "--rate", "1e9"], message="--rate"),
    Case("--delay 100000 (longer than the log)", lambda d: ["fuse", _base(d), "--method", "cf", "--delay", "100000",
                                                           "-o", d / "e.csv"], message="--delay", outputs=("e.csv",)),
    Case("--delay -3", lambda d: ["fuse", _base(d), "--method", "cf", "--delay", "-3"], message="--delay"),
    Case("--delay abc", lambda d: ["fuse", _base(d), "--method", "cf", "--delay", "abc"], message="--delay"),
    Case("--skip longer than the log", lambda d: ["fuse", _base(d), "--method", "tilt", "--skip", "1e6"],
         message="--skip"),
    Case("--skip -1", lambda d: ["report", _base(d), "--skip", "-1", "-o", d / "rep"], message="--skip",
         outputs=("rep",)),
    Case("--beta 0", lambda d: ["fuse", _base(d), "--method", "cf", "--beta", "0"], message="--beta"),
    Case("--A2 nan", lambda d: ["fuse", _base(d), "--method", "mkf", "--A2", "nan"], message="--A2"),
    Case("fuse -o the input", lambda d: ["fuse", _base(d), "--method", "cf", "-o", d / "run.csv"], message="input"),
    Case("fuse -o a symlink to the input", lambda d: _links(d, "sym"), message="input"),
    Case("fuse -o a hard link to the input", lambda d: _links(d, "hard"), message="input"),
    Case("fuse -o sub/../input", lambda d: (d.joinpath("sub").mkdir(), ["fuse", _base(d), "--method", "cf", "-o",
                                                                         f"{d}/sub/../run.csv"])[1], message="input"),
    Case("identify -o the input", lambda d: ["identify", _base(d), "-o", d / "run.csv"], message="input"),
    Case("identify -o and --plot one file", lambda d: ["identify", _base(d), "-o", d / "x.png", "--plot", d / "x.png"],
         message="same file", outputs=("x.png",)),
    Case("tune --params p -o p", lambda d: (_text(d, "p.toml", "recommended = \"cf\"\n"),
                                           ["tune", _base(d), "--params", d / "p.toml", "-o", d / "p.toml"])[1],
         message="input"),
    Case("report -o a file", lambda d: ["report", _base(d), "-o", _text(d, "taken", "mine\n")], message="is a file"),
    Case("report -o DIR holding an input named like a figure", lambda d: (
        d.joinpath("rep").mkdir(), shutil.copy(_base(d), d / "rep" / "delay.png"),
        ["report", d / "rep" / "delay.png", "-o", d / "rep"])[2], message="input"),
    Case("fuse -o into a missing directory", lambda d: ["fuse", _base(d), "--method", "cf", "-o", d / "no" / "e.csv"],
         message="does not exist"),
    Case("fuse -o under a regular file", lambda d: ["fuse", _base(d), "--method", "tilt", "-o", d / "run.csv" / "e.csv"],
         message="not a directory"),
    Case("report -o under a regular file", lambda d: ["report", _base(d), "-o", d / "run.csv" / "rep"],
         message="not a directory"),
    Case("simulate -o into a missing directory", lambda d: ["simulate", "swing", "-o", d / "no" / "s.csv"],
         message="does not exist"),
    Case("fuse -o an unwritable directory", lambda d: ["fuse", _base(d), "--method", "tilt", "-o",
                                                      _readonly_dir(d) / "e.csv"],
         exit_codes=(0,) if os.geteuid() == 0 else (2,), message="" if os.geteuid() == 0 else "cannot write"),
    Case("truncated MCAP", lambda d: ["info", _truncated_mcap(d), "--json"], exit_codes=(0, 2), message="truncated"),
    Case("wrong topic", lambda d: ["info", SAMPLES / "swing.mcap", "--map", "gyro=/nope.angular_velocity.y"],
         message="/nope"),
    Case("--time-source on a CSV", lambda d: ["info", _base(d), "--time-source", "header"], message="--time-source"),
    Case("unknown --map channel", lambda d: ["info", _base(d), "--map", "foo=bar"], message="foo"),
    Case("unknown --unit", lambda d: ["info", _base(d), "--unit", "gyro=furlongs"], message="--unit gyro=furlongs"),
    Case("a directory as LOG", lambda d: ["info", d]),
    Case("a missing LOG", lambda d: ["fuse", d / "nothere.csv", "--method", "cf"], message="nothere.csv"),
    Case("three rows only", lambda d: ["identify", _csv(d, "short.csv", _swing_frame(3))], message="short"),
    Case("check --update --expected = the log", lambda d: ["check", _base(d), "--expected", d / "run.csv", "--update"]),
    Case("check: expected file not JSON", lambda d: ["check", "--expected", _text(d, "e.json", "{oops")],
         message="json"),
    Case("check: --map without LOG", lambda d: ["check", "--expected", _expected_file(d)[1], "--map", "gyro=gyro_dps"],
         message="LOG"),
    Case("Excel CSV (byte-order mark, CRLF)", lambda d: ["info", _excel_csv(d)], exit_codes=(0,)),
    Case("';' CSV with decimal commas", lambda d: ["fuse", _comma_csv(d), "--method", "cf", "--delay", "30"],
         exit_codes=(0,)),
    Case("CSV with a unit row (gyro in rad/s)", lambda d: ["info", _unit_row_csv(d), "--json"], exit_codes=(0,)),
    Case("wall-clock time (t0 = 1.7e9 s)", lambda d: ["identify", _shifted(d), "--json"], exit_codes=(0,),
         extra=_same_identification),
    Case("rosbag2 directory", lambda d: ["info", _bag_dir(d)], exit_codes=(0,)),
    Case("JointState joint by name", lambda d: ["info", _mcap(d), "--map", "encoder=/joint_states.position[pendulum]"],
         exit_codes=(0,)),
    Case("JointState: a wrong joint name", lambda d: ["info", _mcap(d), "--map", "encoder=/joint_states.position[pivot]"],
         message="pendulum"),
    Case("PlotJuggler slash path", lambda d: ["info", _mcap(d), "--map", "gyro=/imu/data/angular_velocity/y"],
         exit_codes=(0,)),
    Case("MCAP --map tilt=/joint_states.name (strings)", lambda d: ["info", _mcap(d), "--map",
                                                                     "tilt=/joint_states.name"],
         message="'pendulum'", extra=_no_empty_field_list),
    Case("all-zero gyro: fuse", lambda d: ["fuse", _constant_gyro(d), "--method", "cf", "-o", d / "e.csv"],
         message="--map gyro=", outputs=("e.csv",)),
    Case("all-zero gyro: report", lambda d: ["report", _constant_gyro(d), "-o", d / "rep"], message="carries no signal",
         outputs=("rep",)),
    Case("all-zero gyro: tune", lambda d: ["tune", _constant_gyro(d), "--methods", "cf", "-o", d / "p.toml"],
         message="carries no signal", outputs=("p.toml",)),
    Case("all-zero gyro: check --update", lambda d: ["check", _constant_gyro(d), "--expected", d / "e.json", "--update"],
         message="carries no signal", outputs=("e.json",)),
    Case("constant tilt", lambda d: ["identify", _with_frame("flat_tilt.csv", tilt_deg=3.0)(d)],
         message="tilt is 3 deg in all"),
    Case("constant encoder: fuse goes on without it", lambda d: ["fuse", _with_frame("flat_enc.csv", encoder_deg=1.0)(d),
                                                                "--method", "cf", "--delay", "30"],
         exit_codes=(0,), message="encoder left out"),
    Case("constant encoder: tune refuses", lambda d: ["tune", _with_frame("flat_enc.csv", encoder_deg=1.0)(d),
                                                     "--methods", "cf", "-o", d / "p.toml"],
         message="encoder is 1 deg in all", outputs=("p.toml",)),
    Case("gyro column of 1e308", lambda d: ["fuse", _with_frame("huge.csv", gyro_dps=1e308)(d), "--method", "cf"],
         message="beyond 1e+06 deg/s"),
    Case("a few gyro samples of 1e308", lambda d: ["fuse", _spikes(d), "--method", "cf", "--delay", "30"],
         exit_codes=(0,), message="7 of 3500 samples beyond 1e+06 deg/s"),
    Case("check --update --decimal , (recorded, replayed)", _check_decimal, exit_codes=(0,),
         extra=_assert_decimal_recorded),
    Case("report: an all-zero-gyro log of two", lambda d: ["report", _base(d), _constant_gyro(d), "-o", d / "rep"],
         message="could not be reported", partial_ok=True,
         extra=lambda d, res: _assert_batch(d, "zero_gyro.csv", "carries no signal")),
    Case("report: one bad log of two", lambda d: ["report", _base(d), _text(d, "h.csv", "time_s,tilt_deg,gyro_dps\n"),
                                                  "-o", d / "rep"],
         message="could not be reported", partial_ok=True,
         extra=lambda d, res: _assert_batch(d, "h.csv", "header")),
    *TIME_CELLS,
    *SIMULATE_OPTIONS,
]


def _assert_batch(d: Path, bad: str, why: str) -> None:
    md = (d / "rep" / "report.md").read_text()
    assert f"## {d / 'run.csv'}" in md and "Logs not reported" in md and bad in md and why in md
    metrics = json.loads((d / "rep" / "metrics.json").read_text())
    assert [e["log"] for e in metrics["failed"]] == [str(d / bad)]


def _snapshot(d: Path) -> dict[str, str]:
    out = {}
    for p in sorted(d.rglob("*")):
        if p.is_file() and not p.is_symlink():
            out[str(p.relative_to(d))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


@pytest.fixture(scope="module")
def base_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("base")
    res = CliRunner().invoke(cli, ["simulate", "swing", "--duration-s", "35", "--seed", "11", "-o",
                                   str(d / "run.csv")], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    _BASE_LOG[:] = [d / "run.csv"]
    return d / "run.csv"


def run_case(case: Case, d: Path):
    args = [str(a) for a in case.setup(d)]
    before = _snapshot(d)
    os.environ.pop("TILTLOG_DEBUG", None)
    with warnings.catch_warnings(record=True) as caught:  # a numpy / Python warning would reach the user
        warnings.simplefilter("always")
        res = CliRunner().invoke(cli, args, catch_exceptions=True)
    after = _snapshot(d)
    stray = [f"{w.category.__name__}: {w.message}" for w in caught]
    return args, before, after, res, stray


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_trial(case, base_log, tmp_path):
    d = tmp_path / "case"
    d.mkdir()
    try:
        args, before, after, res, stray = run_case(case, d)
        err = res.stderr
        assert not stray, stray  # no RuntimeWarning (overflow, invalid value, ...) on the way
        assert "Warning:" not in err and "RuntimeWarning" not in err, err
        said = [ln for ln in err.splitlines() if ln.startswith("tiltlog: warning:")]
        assert len(said) == len(set(said)), err  # each warning once
        assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
        assert "Traceback" not in res.output + err and "internal error" not in err
        assert res.exit_code in case.exit_codes, (res.exit_code, err)
        assert case.message.lower() in err.lower(), err
        for name, digest in before.items():  # every input as it was
            assert after.get(name) == digest, f"{name} changed"
        assert not [n for n in after if n.endswith(".tmp") or ".tiltlog-probe" in n]
        if res.exit_code != 0 and not case.partial_ok:
            assert set(after) == set(before), f"partial output: {set(after) - set(before)}"
            for out in case.outputs:
                assert not (d / out).exists()
            lines = [ln for ln in err.splitlines() if ln.startswith("tiltlog: error:")]
            assert len(lines) == 1, err  # one error line
            assert "np.float" not in err and "np.int" not in err
        if case.extra is not None:
            case.extra(d, res)
    finally:
        ro = d / "ro"
        if ro.exists():
            os.chmod(ro, 0o755)


def main() -> None:  # pragma: no cover - prints the report's table
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        base.mkdir()
        CliRunner().invoke(cli, ["simulate", "swing", "--duration-s", "35", "--seed", "11", "-o", str(base / "run.csv")])
        _BASE_LOG[:] = [base / "run.csv"]
        print("| # | input | command | exit | what it said |")
        print("|---|---|---|---|---|")
        for i, case in enumerate(CASES, 1):
            d = Path(tmp) / f"c{i}"
            d.mkdir()
            args, _, _, res, stray = run_case(case, d)
            if (d / "ro").exists():
                os.chmod(d / "ro", 0o755)
            lines = [ln for ln in res.stderr.splitlines() if "error" in ln or "warning" in ln] or [res.stdout.splitlines()[0] if res.stdout else ""]
            said = lines[0].replace(str(d) + "/", "").replace(str(SAMPLES) + "/", "").replace("|", "\\|")
            print(f"| {i} | {case.name} | `{args[0]}` | {res.exit_code} | {said[:160]} |")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
