"""`tiltlog export` takes the one resolution (issue 21 items 3-4): `--log`, `--rate`, `--gyro-range`, `--prefix`,
the same bytes for the same inputs, `extern "C"`, two filters in one program, C++.

The compiled C (double) equals `fuse` within 1e-9 deg on a log that clips when the tuning log did not and on a
jittered-clock log; `--float` within the bound of tests/test_export.py.
"""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from test_export import CFLAGS, COMPILERS, DOUBLE_TOL_DEG, FLOAT_BOUND_DEG, REPLAY, build, paramset_for, replay
from tiltlog.cli import cli
from tiltlog.export import NO_RAIL_WARNING, export_filter, write_export
from tiltlog.io import load_log
from tiltlog.io.params_file import read_params
from tiltlog.paramset import ParamSet
from tiltlog.resolve import rate_mismatch
from tiltlog.sysid.model import SensorModel

pytestmark = pytest.mark.skipif(not COMPILERS, reason="no C compiler (cc); .ci/run installs gcc")
GXX = shutil.which("g++")


def invoke(*args, ok=True):
    res = CliRunner().invoke(cli, [str(a) for a in args])
    if ok:
        assert res.exit_code == 0, res.output
    return res


def max_c_vs_fuse(params, log_path, method, out, *, single=False, export_args=()):
    """export --log LOG, compile, replay fuse --inputs of LOG through it: max |C - fuse| in deg."""
    est = out / f"{method}.csv"
    invoke("fuse", log_path, "--params", params, "--method", method, "-o", est, "--inputs")
    d = out / f"c_{method}_{single}"
    res = invoke("export", "--params", params, "--method", method, "-o", d, "--log", log_path, *export_args,
                 *(["--float"] if single else []))
    exported = export_filter(ParamSet.from_tables(read_params(params), source=str(params)), method, single=single,
                             log=load_log(str(log_path)))
    assert (d / "tiltlog_filter.c").read_text() == exported.source
    exe = build(exported, d)
    df = pd.read_csv(est)
    _, theta = replay(exe, df.gyro_dps, df.tilt_deg, df.tilt_new)
    return float(np.max(np.abs(theta - df.theta_deg.to_numpy()))), exported, res


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    """A calm swing (the gyro never clips) identified into calm.toml; a run of the same rig that clips at 40 deg/s;
    a jittered-clock run at 100.001 Hz."""
    d = tmp_path_factory.mktemp("rig")
    calm, clip, jit = d / "calm.csv", d / "clip.csv", d / "jitter.csv"
    invoke("simulate", "swing", "-o", calm, "--duration-s", "30", "--seed", "1")
    invoke("simulate", "fast", "-o", clip, "--duration-s", "30", "--seed", "2", "--gyro-range-dps", "40")
    invoke("simulate", "swing", "-o", jit, "--duration-s", "30", "--seed", "3", "--gyro-rate-hz", "100.001",
           "--encoder-rate-hz", "100.001", "--truth-rate-hz", "100.001", "--jitter-s", "0.0005")
    params = d / "calm.toml"
    invoke("identify", calm, "-o", params)
    assert "gyro_saturation_dps" not in read_params(params)["identified"]
    return d, params, calm, clip, jit


@pytest.mark.slow
def test_c_equals_fuse_on_a_log_that_clips_when_the_tuning_log_did_not(rig):
    d, params, _, clip, _ = rig
    log = load_log(str(clip))
    assert log.gyro_saturation_fraction > 0.01
    for method in ("model", "horizon"):
        err, exported, _ = max_c_vs_fuse(params, clip, method, d)
        assert err <= DOUBLE_TOL_DEG, f"{method}: {err:.3g} deg"
        if method == "model":       # the log's rail, taken as fuse takes it
            assert exported.params.gyro_range_dps == pytest.approx(log.gyro_saturation_dps)
            assert "(log: this log's gyro clips at" in exported.header and not exported.warnings
    ferr, _, _ = max_c_vs_fuse(params, clip, "model", d, single=True)
    assert ferr <= FLOAT_BOUND_DEG["model"], ferr
    # without --log the file has no rail: said plainly, and the C does not rebuild the peaks
    res = invoke("export", "--params", params, "--method", "model", "-o", d / "norail")
    assert NO_RAIL_WARNING in res.stderr
    assert "WARNING: " + NO_RAIL_WARNING in (d / "norail" / "tiltlog_filter.h").read_text()
    # --gyro-range (a flag) gives the rail, said as a flag
    flagged = export_filter(ParamSet.from_tables(read_params(params), source="calm.toml"), "model", gyro_range_dps=40.0)
    assert flagged.params.gyro_range_dps == 40.0 and not flagged.warnings
    assert "gyro_range_dps = 40.0  (flag: given)" in flagged.header


@pytest.mark.slow
def test_c_equals_fuse_on_a_jittered_clock_log(rig):
    d, params, _, _, jit = rig
    log = load_log(str(jit))
    file_hz = ParamSet.from_tables(read_params(params)).identified.sample_rate_hz
    assert log.sample_rate_hz != file_hz
    for method in ("paper", "model"):
        err, exported, _ = max_c_vs_fuse(params, jit, method, d)
        assert exported.sample_rate_hz == log.sample_rate_hz
        assert err <= DOUBLE_TOL_DEG, f"{method}: {err:.3g} deg"
    # the constants at the file's rate instead (no --log): measurably off the replay of this log
    ps = ParamSet.from_tables(read_params(params), source="calm.toml")
    at_file = export_filter(ps, "model")
    assert at_file.sample_rate_hz == file_hz
    # --rate: the MCU loop's rate, said as a flag
    mcu = export_filter(ps, "paper", sample_rate_hz=250.0)
    assert mcu.sample_rate_hz == 250.0 and "(flag: --rate 250 Hz)" in mcu.header


def test_fuse_warns_when_the_logs_rate_differs_from_the_files():
    ps = paramset_for(SensorModel("first_order", delay_s=0.1, tau_s=0.3), {})
    assert rate_mismatch(ps, 100.05) is None                        # 0.05 %: within 0.1 %
    w = rate_mismatch(ps, 100.2)
    assert w is not None and "100.2 Hz differs from sim.toml's 100 Hz by 0.2 %" in w


SENSOR = SensorModel("first_order", delay_s=0.12, tau_s=0.25, accel_s2=0.004)


def test_same_inputs_give_the_same_bytes_wherever_they_are(tmp_path):
    """No absolute path, no date: the same params file in two directories exports to identical files."""
    src = paramset_for(SENSOR, {"paper": {"beta_rad_s": 0.7}}).to_tables()
    outs = []
    for k in range(2):
        where = tmp_path / f"dir{k}" / "deep"
        where.mkdir(parents=True)
        p = where / "rig.toml"
        from tiltlog.io.params_file import write_params

        write_params(p, src)
        out = tmp_path / f"out{k}"
        invoke("export", "--params", p, "--method", "paper", "-o", out)
        outs.append({f.name: f.read_bytes() for f in sorted(out.iterdir())})
    assert outs[0] == outs[1] and set(outs[0]) == {"tiltlog_filter.h", "tiltlog_filter.c"}
    text = b"".join(outs[0].values()).decode()
    assert str(tmp_path) not in text and "generated 20" not in text and "rig.toml" in text
    assert "beta_rad_s = 0.7  (tuned: [paper] of rig.toml)" in text
    assert "delay_samples = 37  (identified: group delay 370 ms of [identified] of rig.toml at 100 Hz)" in text
    assert "A1_deg2 = 0.5  (default: tiltlog default at 100 Hz)" in text


def test_extern_c_and_prefix_errors():
    ps = paramset_for(SENSOR, {})
    h = export_filter(ps, "model").header
    assert '#ifdef __cplusplus\nextern "C" {\n#endif' in h and h.count("#ifdef __cplusplus") == 2
    from tiltlog.errors import ParamsError

    for bad in ("9lives", "a-b", "", "x" * 40):
        with pytest.raises(ParamsError, match="not a C identifier"):
            export_filter(ps, "model", prefix=bad)


MAIN = r"""
#include <stdio.h>
#include "pitch_filter.h"
#include "roll_filter.h"
int main(void)
{
    pitch_filter p; roll_filter r;
    double g, t; int n;
    pitch_filter_init(&p); roll_filter_init(&r);
    while (scanf("%lf %lf %d", &g, &t, &n) == 3) {
        double a = pitch_filter_step(&p, g, t, n);
        double b = roll_filter_step(&r, g, t, n);
        printf("%.17g %.17g\n", a, b);
    }
    return PITCH_SAMPLE_RATE_HZ > 0 && ROLL_SAMPLE_RATE_HZ > 0 ? 0 : 1;
}
"""


def _link_two(tmp_path, compiler, lang_args):
    from test_export import rig as sim_rig

    ps = paramset_for(SENSOR, {"paper": {"beta_rad_s": 0.7}})
    a = export_filter(ps, "paper", prefix="pitch")
    b = export_filter(ps, "model", prefix="roll")
    assert a.file_names == ("pitch_filter.h", "pitch_filter.c") and "tiltlog_filter" not in a.header + a.source
    assert "TL_" not in a.header + a.source and "PITCH_MKF_N" in a.header + a.source
    d = tmp_path / compiler
    write_export(a, d)
    write_export(b, d)
    (d / "main.c").write_text(MAIN)
    exe = d / "two"
    flags = [f for f in CFLAGS if not f.startswith("-std=")]
    cmd = [compiler, *lang_args, *flags, "-I", str(d), str(d / "pitch_filter.c"), str(d / "roll_filter.c"),
           str(d / "main.c"), "-o", str(exe), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, f"{' '.join(cmd)}\n{res.stderr}"
    import dataclasses

    from tiltlog.analysis import fuse_log

    log = sim_rig(SENSOR, 37.0, seed=5)
    text = "\n".join(f"{g!r} {t!r} {int(n)}" for g, t, n in zip(log.gyro_dps.tolist(), log.tilt_deg.tolist(),
                                                                log.tilt_new))
    out = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True).stdout
    got = np.array(out.split(), dtype=float).reshape(-1, 2)
    calm = dataclasses.replace(log, encoder_deg=None)
    for col, method in ((0, "paper"), (1, "model")):
        want = fuse_log(calm, method=method, paramset=ps).result.estimate.theta_deg
        np.testing.assert_allclose(got[:, col], want, rtol=0, atol=DOUBLE_TOL_DEG, err_msg=f"{compiler} {method}")


def test_two_prefixed_filters_link_into_one_program(tmp_path):
    _link_two(tmp_path, "cc", ["-std=c99"])


@pytest.mark.skipif(GXX is None, reason="no C++ compiler (g++)")
def test_the_export_compiles_as_cplusplus(tmp_path):
    """g++ -x c++: the generated files and a C++ main that includes both headers."""
    _link_two(tmp_path, "g++", ["-x", "c++", "-std=c++11"])
    # the single-filter bench too, float
    exported = export_filter(paramset_for(SENSOR, {}), "model", single=True)
    write_export(exported, tmp_path / "f")
    cmd = [GXX, "-x", "c++", "-std=c++11", "-Wall", "-Wextra", "-Werror", "-DREAL=float", "-I", str(tmp_path / "f"),
           str(tmp_path / "f" / "tiltlog_filter.c"), str(REPLAY), "-o", str(tmp_path / "f" / "bench"), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
