"""`tiltlog export`: the generated C, compiled with the system compiler, equals `fuse` on the same inputs.

Double within 1e-9 deg; float within the measured bound documented in the README (FLOAT_BOUND_DEG).
Each generated filter is compiled once (module fixtures); the test bench is tests/c/replay.c.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from filters_sim import simulate
from tiltlog.analysis import fuse_log
from tiltlog.cli import cli
from tiltlog.export import EXPORTABLE, export_filter, write_export
from tiltlog.io import load_log
from tiltlog.io.params_file import read_params
from tiltlog.paramset import ParamSet
from tiltlog.sysid.model import SensorModel

ROOT = Path(__file__).resolve().parents[1]
REPLAY = ROOT / "tests" / "c" / "replay.c"
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2",
          # beyond the issue's flags: what a firmware build on a single-precision FPU would turn on
          "-Wshadow", "-Wdouble-promotion", "-Wconversion", "-Wno-sign-conversion"]
COMPILERS = [c for c in ("cc", "clang") if shutil.which(c)]
DOUBLE_TOL_DEG = 1e-9
#: Float export vs the double replay, measured (README "Put it on the microcontroller").
FLOAT_BOUND_DEG = {m: 5e-4 for m in EXPORTABLE}

pytestmark = pytest.mark.skipif(not COMPILERS, reason="no C compiler (cc); .ci/run installs gcc")


def build(exported, where: Path, compiler: str = "cc") -> Path:
    """Write the export into ``where`` and compile it with the test bench; returns the binary."""
    write_export(exported, where)
    exe = where / f"replay_{compiler}"
    cmd = [compiler, *CFLAGS, f"-DREAL={exported.real}", "-I", str(where), str(where / "tiltlog_filter.c"),
           str(REPLAY), "-o", str(exe), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, f"{' '.join(cmd)}\n{res.stderr}"
    return exe


def build_all(jobs: dict) -> dict:
    """``{key: (exported, where)}`` -> ``{key: binary}``, two compilers at a time."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {k: pool.submit(build, e, d) for k, (e, d) in jobs.items()}
        return {k: f.result() for k, f in futures.items()}


def replay(exe: Path, gyro, tilt, new) -> tuple[int, np.ndarray]:
    """Run the compiled filter over the inputs: (sizeof(tiltlog_filter), estimates)."""
    text = "\n".join(f"{g!r} {t!r} {int(n)}" for g, t, n in zip(np.asarray(gyro, float).tolist(),
                                                                 np.asarray(tilt, float).tolist(), new))
    res = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True)
    vals = np.array(res.stdout.split(), dtype=float)
    return int(vals[0]), vals[1:]


# ------------------------------------------------------------------ sample logs, end to end through the CLI
@pytest.fixture(scope="module")
def fast_params(tmp_path_factory):
    """identify -o on the shipped fast log: a clipping gyro, 75 Hz tilt updates on a 100 Hz grid, a lag."""
    d = tmp_path_factory.mktemp("params")
    p = d / "params.toml"
    res = CliRunner().invoke(cli, ["identify", str(ROOT / "sample_logs" / "fast.csv"), "-o", str(p)])
    assert res.exit_code == 0, res.output
    return p


LOGS = ("fast.csv", "swing.csv", "one_direction.csv")


@pytest.fixture(scope="module")
def cli_exports(fast_params, tmp_path_factory):
    """Every method exported through the CLI with --log (each sample log's evidence, as fuse takes it), double
    (and float on fast.csv), each compiled once."""
    jobs = {}
    ps = ParamSet.from_tables(read_params(fast_params), source=str(fast_params))
    for log_name in LOGS:
        log = read_log_for_test(log_name)
        for method in EXPORTABLE:
            for single in ((False, True) if log_name == "fast.csv" else (False,)):
                d = tmp_path_factory.mktemp(f"{method}_{'float' if single else 'double'}")
                args = ["export", "--params", str(fast_params), "--method", method, "-o", str(d),
                        "--log", str(ROOT / "sample_logs" / log_name)] + (["--float"] if single else [])
                res = CliRunner().invoke(cli, args)
                assert res.exit_code == 0, res.output
                assert "bytes" in res.output and "operations per step" in res.output
                exported = export_filter(ps, method, single=single, log=log)
                assert (d / "tiltlog_filter.c").read_text() == exported.source
                assert (d / "tiltlog_filter.h").read_text() == exported.header
                jobs[log_name, method, single] = (exported, d)
    exes = build_all(jobs)
    return {k: (jobs[k][0], exes[k]) for k in jobs}


@pytest.mark.slow
@pytest.mark.parametrize("log_name", LOGS)
def test_cli_export_log_equals_fuse_inputs_on_the_sample_logs(log_name, fast_params, cli_exports, tmp_path):
    for method in EXPORTABLE:
        est = tmp_path / f"{method}.csv"
        res = CliRunner().invoke(cli, ["fuse", str(ROOT / "sample_logs" / log_name), "--params", str(fast_params),
                                       "--method", method, "-o", str(est), "--inputs"])
        assert res.exit_code == 0, res.output
        df = pd.read_csv(est)
        for single in ((False, True) if log_name == "fast.csv" else (False,)):
            exported, exe = cli_exports[log_name, method, single]
            size, theta = replay(exe, df.gyro_dps, df.tilt_deg, df.tilt_new)
            assert size == exported.state_bytes
            err = np.max(np.abs(theta - df.theta_deg.to_numpy()))
            bound = FLOAT_BOUND_DEG[method] if single else DOUBLE_TOL_DEG
            assert err <= bound, f"{log_name} {method} {exported.real}: {err:.3g} deg > {bound:g}"


@pytest.fixture(scope="module")
def scaled_exports(fast_params, tmp_path_factory):
    """The fast log's params file with ``gyro_scale = 0.9`` in [model] and [mkf], exported through the CLI with
    ``--log`` a copy of the fast log without its encoder (a log from the field: the file runs as it is)."""
    d = tmp_path_factory.mktemp("scaled")
    p = d / "scaled.toml"
    p.write_text(fast_params.read_text() + "\n[model]\ngyro_scale = 0.9\n\n[mkf]\ngyro_scale = 0.9\n")
    field = d / "field.csv"
    pd.read_csv(ROOT / "sample_logs" / "fast.csv").drop(columns=["encoder_deg", "truth_deg"]).to_csv(field, index=False)
    jobs = {}
    for method, single in (("model", False), ("model", True), ("mkf", False)):
        out = d / f"{method}_{single}"
        res = CliRunner().invoke(cli, ["export", "--params", str(p), "--method", method, "-o", str(out),
                                       "--log", str(field)] + (["--float"] if single else []))
        assert res.exit_code == 0, res.output
        jobs[method, single] = (export_filter(ParamSet.from_tables(read_params(p), source=str(p)), method,
                                              single=single, log=load_log(str(field))), out)
    exes = build_all(jobs)
    return p, field, {k: (jobs[k][0], exes[k]) for k in jobs}


def test_a_gyro_scale_is_exported_and_equals_fuse(scaled_exports, tmp_path):
    p, field, builds = scaled_exports
    for (method, single), (exported, exe) in builds.items():
        assert exported.params.gyro_scale == 0.9
        assert "static const double TL_GYRO_SCALE = 0.90000000000000002;" in exported.source or single
        assert f"gyro_scale = 0.9  (tuned: [{method}] of {p.name})" in exported.header
        est = tmp_path / f"{method}.csv"
        res = CliRunner().invoke(cli, ["fuse", str(field), "--params", str(p),
                                       "--method", method, "-o", str(est), "--inputs"])
        assert res.exit_code == 0, res.output
        df = pd.read_csv(est)
        _, theta = replay(exe, df.gyro_dps, df.tilt_deg, df.tilt_new)
        err = np.max(np.abs(theta - df.theta_deg.to_numpy()))
        assert err <= (FLOAT_BOUND_DEG[method] if single else DOUBLE_TOL_DEG), f"{method} {exported.real}: {err:.3g}"
        # the scale matters here: the same filter without it is far off
        unscaled = fuse_log(load_log(str(field)), method=method, paramset=ParamSet.from_tables(
            {**read_params(p), method: {}}, source="unscaled")).result.estimate.theta_deg
        assert np.max(np.abs(unscaled - df.theta_deg.to_numpy())) > 100 * DOUBLE_TOL_DEG


def read_log_for_test(name: str = "fast.csv"):
    return load_log(str(ROOT / "sample_logs" / name))


def test_the_fast_log_exercises_every_correction(fast_params):
    exported = export_filter(ParamSet.from_tables(read_params(fast_params), source=str(fast_params)), "model")
    assert math.isfinite(exported.params.gyro_range_dps) and exported.params.gyro_lag_s > 0
    assert exported.sensor.accel_s2 > 0 and exported.sensor.kind == "moving_average"
    for name in ("TL_RAIL_DPS", "TL_GYRO_LAG_RATIO", "TL_ACCEL_S2", "TL_MA_SCALE"):
        assert name in exported.source
    h = exported.header
    assert "method 'model' (double)" in h and "sample rate: 100 Hz" in h and fast_params.name in h
    assert str(fast_params.parent) not in h + exported.source             # no absolute path
    assert "gyro_range_dps = " in h and f"(identified: gyro rail of [identified] of {fast_params.name})" in h
    assert f"state: {exported.state_bytes} bytes" in h and f"about {exported.ops_per_step} floating-point" in h


def test_fuse_inputs_round_trip_exactly(tmp_path):
    from tiltlog.io import load_log

    path = ROOT / "sample_logs" / "fast.csv"
    est = tmp_path / "e.csv"
    res = CliRunner().invoke(cli, ["fuse", str(path), "--method", "kf", "-o", str(est), "--inputs"])
    assert res.exit_code == 0, res.output
    header = est.read_text().splitlines()[0]
    src_time = pd.read_csv(path, usecols=[0]).columns[0]
    assert header == f"{src_time},theta_deg,bias_dps,gyro_corrected_dps,gyro_dps,tilt_deg,tilt_new" or \
        header == f"{src_time},theta_deg,bias_dps,gyro_dps,tilt_deg,tilt_new"
    rows = [line.split(",") for line in est.read_text().splitlines()[1:]]
    df = pd.DataFrame([[float(v) for v in r] for r in rows], columns=header.split(","))
    log = load_log(str(path))
    assert np.array_equal(df.gyro_dps.to_numpy(), log.gyro_dps)
    assert np.array_equal(df.tilt_deg.to_numpy(), log.tilt_deg)
    assert np.array_equal(df.tilt_new.to_numpy().astype(bool), log.tilt_new)
    assert np.allclose(df[src_time].to_numpy() - df[src_time].iloc[0], log.t_s, rtol=0, atol=1e-12)
    assert not np.all(log.tilt_new)                       # the 75 Hz tilt: an irregular pattern
    res = CliRunner().invoke(cli, ["fuse", str(path), "--method", "kf", "--inputs"])
    assert res.exit_code == 2 and "--inputs needs -o" in res.output


# ------------------------------------------------------------------ simulated rigs, through the API
RAIL = 30.0


def rig(sensor, update_hz, seed, seconds=20.0, amp_deg=14.0):
    log, _ = simulate(seed=seed, fs=100.0, duration_s=seconds, sensor=sensor, update_hz=update_hz, amp_deg=amp_deg)
    return dataclasses.replace(log, gyro_dps=np.clip(log.gyro_dps, -RAIL, RAIL))


def paramset_for(sensor, tables, scale=None):
    ident = {"sample_rate_hz": 100.0, "delay_s": sensor.delay_s, "group_delay_s": sensor.group_delay_s,
             "gyro_lag_s": 0.008, "gyro_saturation_dps": RAIL, "model": sensor.to_dict()}
    if scale is not None:   # identified off 1 beyond its interval: `model` divides it out
        ident.update(gyro_scale=scale, gyro_scale_low=scale - 0.01, gyro_scale_high=scale + 0.01)
    return ParamSet.from_tables({"identified": ident, **tables}, source="sim.toml")


CASES = {
    # name: (sensor, update_hz, method, method table)
    "model_first_order_periodic": (SensorModel("first_order", delay_s=0.12, tau_s=0.25, accel_s2=0.004), 25.0, "model", {}),
    "model_second_order_irregular": (SensorModel("second_order", delay_s=0.08, f0_hz=0.9, zeta=0.6, accel_s2=0.003), 37.0,
                                     "model", {"A1_deg2": 0.2}),
    "model_moving_average_irregular": (SensorModel("moving_average", delay_s=0.15, window_s=0.3, accel_s2=0.005), 37.0,
                                       "model", {}),
    "model_none_every_sample": (SensorModel("none", delay_s=0.1), None, "model", {"q_angle_deg2": 1e-4}),
    "mkf_finite_A2_clipping": (SensorModel("first_order", delay_s=0.2, tau_s=0.2), 25.0, "mkf",
                               {"A2_deg2": 3.0, "gyro_range_dps": RAIL, "gyro_lag_s": 0.008}),
    "paper_finite_A2": (SensorModel("first_order", delay_s=0.2, tau_s=0.2), None, "paper",
                        {"A2_deg2": 5.0, "beta_rad_s": 0.7, "gyro_range_dps": RAIL}),
    "paper_N0": (SensorModel("none", delay_s=0.0), 25.0, "paper", {"delay_samples": 0}),
    "mkf_N0_irregular": (SensorModel("none", delay_s=0.0), 37.0, "mkf", {"delay_samples": 0}),
    "horizon_irregular_clipping": (SensorModel("first_order", delay_s=0.1, tau_s=0.3), 37.0, "horizon",
                                   {"gyro_range_dps": RAIL, "gyro_lag_s": 0.008}),
    "kf_irregular": (SensorModel("first_order", delay_s=0.1, tau_s=0.3), 37.0, "kf", {}),
    "cf_periodic": (SensorModel("first_order", delay_s=0.1, tau_s=0.3), 25.0, "cf", {"beta_rad_s": 2.0}),
    "model_identified_gyro_scale": (SensorModel("first_order", delay_s=0.12, tau_s=0.25, accel_s2=0.004), 37.0,
                                    "model", {}),
    "horizon_gyro_scale_clipping": (SensorModel("first_order", delay_s=0.1, tau_s=0.3), 25.0, "horizon",
                                    {"gyro_range_dps": RAIL, "gyro_lag_s": 0.008, "gyro_scale": 1.1}),
}
#: Cases whose [identified] table says the gyro reads 0.9x the rate.
SCALED = {"model_identified_gyro_scale": 0.9}


@pytest.fixture(scope="module")
def sim_builds(tmp_path_factory):
    jobs, sets = {}, {}
    for name, (sensor, _, method, table) in CASES.items():
        sets[name] = paramset_for(sensor, {method: table} if table else {}, SCALED.get(name))
        jobs[name] = (export_filter(sets[name], method), tmp_path_factory.mktemp(name))
    exes = build_all(jobs)
    return {k: (sets[k], jobs[k][0], exes[k]) for k in jobs}


@pytest.mark.parametrize("name", sorted(CASES))
def test_export_equals_fuse_on_simulated_rigs(name, sim_builds):
    sensor, update_hz, method, _ = CASES[name]
    ps, exported, exe = sim_builds[name]
    log = rig(sensor, update_hz, seed=sorted(CASES).index(name))
    assert np.any(np.abs(log.gyro_dps) >= RAIL)                          # the gyro clips
    # the firmware's log has no encoder: fuse runs the file as it is, as the export without --log does
    est = fuse_log(dataclasses.replace(log, encoder_deg=None), method=method, paramset=ps).result.estimate
    size, theta = replay(exe, log.gyro_dps, log.tilt_deg, log.tilt_new)
    assert size == exported.state_bytes
    assert ("TL_GYRO_SCALE" in exported.source) == (exported.params.gyro_scale != 1.0)
    if name in SCALED:
        assert exported.params.gyro_scale == SCALED[name]
        assert "gyro_scale = 0.9  (identified: gyro scale of [identified] of sim.toml (1 outside its 90 % interval" \
            in exported.header
    np.testing.assert_allclose(theta, est.theta_deg, rtol=0, atol=DOUBLE_TOL_DEG, err_msg=name)


@pytest.mark.skipif(len(COMPILERS) < 2, reason="clang not installed")
def test_clang_compiles_warning_free(sim_builds, tmp_path):
    for name in ("model_second_order_irregular", "mkf_finite_A2_clipping"):
        build(sim_builds[name][1], tmp_path / name, compiler="clang")


# ------------------------------------------------------------------ float over a 10-minute log
@pytest.mark.parametrize("method", ["paper", "model"])
def test_float_bound_over_ten_minutes(method, tmp_path):
    sensor = SensorModel("moving_average", delay_s=0.2, window_s=0.6, accel_s2=0.004)
    log = rig(sensor, 75.0, seed=11, seconds=600.0, amp_deg=20.0)
    ps = paramset_for(sensor, {})
    est = fuse_log(dataclasses.replace(log, encoder_deg=None), method=method, paramset=ps).result.estimate
    exported = export_filter(ps, method, single=True)
    _, theta = replay(build(exported, tmp_path), log.gyro_dps, log.tilt_deg, log.tilt_new)
    err = np.max(np.abs(theta - est.theta_deg))
    assert err <= FLOAT_BOUND_DEG[method], f"{method} float over 10 min: {err:.3g} deg"


# ------------------------------------------------------------------ the generated code
def test_generated_code_is_self_contained(sim_builds):
    for _, exported, _ in sim_builds.values():
        includes = [ln for ln in (exported.header + exported.source).splitlines() if ln.startswith("#include")]
        assert set(includes) <= {"#include <math.h>", '#include "tiltlog_filter.h"'}
        for word in ("malloc", "free(", "printf", "$T"):
            assert word not in exported.source and word not in exported.header, word
        assert "void tiltlog_filter_init(tiltlog_filter *f);" in exported.header
        assert "double tiltlog_filter_step(tiltlog_filter *f, double gyro_dps, double tilt_deg, int tilt_new);" in exported.header
        assert f"state: {exported.state_bytes} bytes" in exported.header
    single = export_filter(sim_builds["model_moving_average_irregular"][0], "model", single=True)
    assert "double" not in single.source and "double" not in single.header.split("*/", 1)[1]


def test_export_errors_are_one_line(tmp_path):
    p = tmp_path / "p.toml"
    p.write_text('[paper]\nbeta_rad_s = 1.0\n')
    runner = CliRunner()
    for args, msg in ((["--method", "tilt"], "cannot export 'tilt'"), (["--method", "model"], "needs the [identified]"),
                      (["--method", "paper"], "no sample rate")):
        res = runner.invoke(cli, ["export", "--params", str(p), "-o", str(tmp_path / "out"), *args])
        assert res.exit_code == 2 and msg in res.output, res.output
