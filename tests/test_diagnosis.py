"""The diagnosis corpus: realistic recording mistakes and real-data quirks, each with the one fix the data points to.

Every case writes a seeded recording of a pendulum rig (``tests/diag_sim.py``: an independent simulator
with a real logger's habits) as a CSV with one mistake, reads it as a user would, and checks what
``fuse`` / ``report`` would say without a params file (the typed findings of the channel and gyro checks,
and the log's warnings): the exact fix is named, and no other ``--unit`` / ``--map`` fix is. Cases that
need the identification (the tilt's gain) run it. The last test measures the gyro-scale interval's
coverage over 50 seeded stepped, irregular motion-capture references (slow).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

sys.path.insert(0, str(Path(__file__).parent))
from diag_sim import Rig, record, to_log, write_csv  # noqa: E402

import tiltlog  # noqa: E402
from tiltlog.cli import cli  # noqa: E402
from tiltlog.errors import TiltlogError  # noqa: E402
from tiltlog.sysid.gyro_scale import estimate_gyro_scale  # noqa: E402

FIX = re.compile(r"--(?:unit|map) [a-z]+=[^\s;,)]+")
D = 40.0


def _fixes(texts) -> set[str]:
    out = set()
    for t in texts:
        found = FIX.findall(t)
        out.update(found)
    return out


def diagnose(path, **load):
    """What a user is told about ``path`` (findings of fuse's checks, the log's warnings) and the findings."""
    log = tiltlog.load(path, **load)
    res = tiltlog.fuse(log, "cf", delay_samples=10)
    texts = list(log.warnings) + [f.text for f in res.findings]
    named = {f.fix for f in res.findings if f.fix}
    for f in named:  # a fix of two options counts as one
        texts = [t.replace(f, "") for t in texts]
    return log, res.findings, named | _fixes(texts)


def rec(seed=1, **kw):
    return record(seed, Rig(duration_s=D, **kw))


# (id, recording kwargs, write_csv kwargs, load kwargs, the fix (None: no fix), the finding code (None: none))
CASES = [
    ("clean encoder rig", {}, {}, {}, None, None),
    ("stepped irregular mocap reference", {"reference": "mocap"}, {}, {}, None, None),
    ("mocap reference, real 0.90 gyro scale", {"reference": "mocap", "gyro_scale": 0.90}, {}, {}, None, "gyro.scale"),
    ("encoder, real 0.92 gyro scale", {"gyro_scale": 0.92}, {}, {}, None, "gyro.scale"),
    ("gyro sign flipped", {"gyro_scale": -1.0}, {}, {}, "--unit gyro=-deg/s", "gyro.sign"),
    ("gyro rad/s read as deg/s", {}, {"gyro_as": "rad/s"}, {}, "--unit gyro=rad/s", "gyro.unit"),
    ("gyro rad/s and flipped", {"gyro_scale": -1.0}, {"gyro_as": "rad/s"}, {}, "--unit gyro=-rad/s", "gyro.unit"),
    ("gyro deg/s read as rad/s", {}, {}, {"unit": ["gyro=rad/s"]}, "--unit gyro=deg/s", "gyro.unit"),
    ("raw LSB gyro, 131/dps", {}, {"gyro_as": "lsb:131"}, {}, "--unit gyro=lsb:131", "gyro.unit"),
    ("raw LSB gyro, 65.5/dps", {}, {"gyro_as": "lsb:65.5"}, {}, "--unit gyro=lsb:65.5", "gyro.unit"),
    ("raw LSB gyro, 16.4/dps read as rad/s", {}, {"gyro_as": "lsb:16.4"}, {"unit": ["gyro=rad/s"]},
     "--unit gyro=lsb:16.4", "gyro.unit"),
    ("raw LSB gyro, flipped", {"gyro_scale": -1.0}, {"gyro_as": "lsb:32.8"}, {}, "--unit gyro=-lsb:32.8", "gyro.unit"),
    ("raw LSB gyro, mocap reference", {"reference": "mocap"}, {"gyro_as": "lsb:131"}, {}, "--unit gyro=lsb:131",
     "gyro.unit"),
    ("tilt and encoder swapped", {}, {"swap": ("tilt", "encoder")}, {}, "--map tilt=encoder --map encoder=tilt",
     "map.swap_tilt_encoder"),
    ("tilt and encoder swapped, own names", {}, {"swap": ("tilt", "encoder"), "names": {"tilt": "tilt_deg",
     "encoder": "enc"}}, {}, "--map tilt=enc --map encoder=tilt_deg", "map.swap_tilt_encoder"),
    ("gyro and encoder swapped", {}, {"swap": ("gyro", "encoder")}, {}, "--map gyro=encoder --map encoder=gyro",
     "map.swap_gyro_encoder"),
    ("tilt in rad read as deg", {}, {"tilt_as": "rad"}, {}, "--unit tilt=rad", "tilt.unit"),
    ("tilt sign flipped", {}, {}, {"unit": ["tilt=-deg"]}, "--unit tilt=deg", "tilt.sign"),
    ("tilt quantised to whole degrees at 100 Hz", {"tilt_update_hz": 100.0, "tilt_quant_deg": 1.0,
     "tilt_noise_deg": 0.0}, {}, {}, None, None),
    ("serial-monitor boot lines before the header", {}, {"preamble": ("CMPS10 init ok", "MPU6050 ready, range 250",
     "calibrating gyro...")}, {}, None, None),
    ("Arduino header ms,enc,tilt,gx", {}, {"names": {"time": "ms", "encoder": "enc", "gyro": "gx"},
     "time_unit": "ms"}, {}, None, None),
    ("micros time column", {}, {"names": {"time": "micros"}, "time_unit": "us"}, {}, None, None),
    ("encoder in counts, told", {}, {"names": {"encoder": "encoder_counts"}, "encoder_as": "counts:4096"},
     {"unit": ["encoder=counts:4096"]}, None, None),
    ("a fast swing, 1.5 Hz", {"swing_hz": 1.5, "amplitude_deg": 15.0}, {}, {}, None, None),
    ("200 Hz logger, slow swing", {"rate_hz": 200.0, "swing_hz": 0.4}, {}, {}, None, None),
]


@pytest.mark.parametrize("name, rig, how, load, fix, code", CASES, ids=[c[0] for c in CASES])
def test_the_corpus_names_the_exact_fix_and_no_wrong_one(tmp_path, name, rig, how, load, fix, code):
    path = tmp_path / "log.csv"
    write_csv(path, rec(**rig), **how)
    log, findings, named = diagnose(path, **load)
    assert named == ({fix} if fix else set()), (name, named, [f.text for f in findings])
    codes = [f.code for f in findings if f.severity in ("block", "warn")]
    assert codes == ([code] if code else []), (name, codes)
    if fix:
        assert [f.fix for f in findings if f.blocks] == [fix]
        fixed = tiltlog.load(path, **_apply(fix, load))     # the fix, applied, clears it
        _, after, left = diagnose(path, **_apply(fix, load))
        assert not [f for f in after if f.blocks] and not left, (name, [f.text for f in after])
        del fixed
    else:
        assert not [f for f in findings if f.blocks]


def _apply(fix: str, load: dict) -> dict:
    """``load`` with the options of ``fix`` (``--unit a=b --map c=d``) in place of the ones they replace."""
    out = {"map": list(load.get("map", [])), "unit": list(load.get("unit", []))}
    for opt, item in re.findall(r"--(unit|map) (\S+)", fix):
        ch = item.split("=", 1)[0]
        out[opt] = [i for i in out[opt] if i.split("=", 1)[0] != ch] + [item]
    return {**load, **out}


def test_a_real_scale_error_is_measured_on_a_stepped_reference_and_the_model_divides_it_out(tmp_path):
    path = tmp_path / "mocap.csv"
    write_csv(path, rec(3, reference="mocap", gyro_scale=0.9))
    log = tiltlog.load(path)
    g = estimate_gyro_scale(log)
    assert g.interval[0] <= 0.9 <= g.interval[1] and g.significant and g.correction == pytest.approx(0.9, abs=0.004)
    _, findings, named = diagnose(path)
    (f,) = findings
    assert f.code == "gyro.scale" and f.severity == "warn" and "0.90" in f.text and not named


def test_the_quantised_tilt_updates_at_its_own_rate_and_a_held_one_does_not(tmp_path):
    q, h = tmp_path / "q.csv", tmp_path / "h.csv"
    write_csv(q, rec(6, tilt_update_hz=100.0, tilt_quant_deg=1.0, tilt_noise_deg=0.0))
    write_csv(h, rec(6, tilt_update_hz=75.0))
    lq, lh = tiltlog.load(q), tiltlog.load(h)
    assert lq.channels["tilt"].update_rate_hz == pytest.approx(100.0) and lq.channels["tilt"].held_fraction == 0.0
    assert lq.tilt_new.all()
    assert lh.channels["tilt"].update_rate_hz == pytest.approx(75.0, rel=0.03)
    assert 0.2 < lh.channels["tilt"].held_fraction < 0.3 and 0.7 < lh.tilt_new.mean() < 0.8


def test_boot_lines_are_skipped_with_a_warning_naming_how_many_and_skip_rows_says_it(tmp_path):
    path = tmp_path / "boot.csv"
    write_csv(path, rec(), preamble=("CMPS10 init ok", "MPU6050 ready, range 250", "calibrating gyro..."))
    log = tiltlog.load(path)
    (w,) = [w for w in log.warnings if "before the header" in w]
    assert "3 line(s)" in w and "--skip-rows" in w
    told = tiltlog.load(path, skip_rows=3)
    assert not [w for w in told.warnings if "before the header" in w]
    np.testing.assert_array_equal(told.gyro_dps, log.gyro_dps)
    res = CliRunner().invoke(cli, ["info", str(path), "--skip-rows", "3"], catch_exceptions=False)
    assert res.exit_code == 0 and "before the header" not in res.stderr


def test_several_gyro_axes_are_the_ambiguity_error_and_counts_need_their_turn(tmp_path):
    path = tmp_path / "axes.csv"
    t = np.arange(2000) / 100.0
    lines = ["millis,tilt,gx,gy,gz,enc"] + [f"{int(v * 1000)},{np.sin(v):.4f},{np.cos(v):.4f},0.1,0.2,{np.sin(v):.4f}"
                                          for v in t]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(TiltlogError, match=r"ambiguous gyro channel: columns 'gx', 'gy', 'gz'.*--map gyro=COLUMN"):
        tiltlog.load(path)
    log = tiltlog.load(path, map={"gyro": "gx"})
    assert log.sample_rate_hz == pytest.approx(100.0) and log.channels["encoder"].source == "column 'enc'"
    counts = tmp_path / "counts.csv"
    write_csv(counts, rec(), names={"encoder": "encoder_counts"}, encoder_as="counts:4096")
    with pytest.raises(TiltlogError, match=r"--unit encoder=counts:4096"):
        tiltlog.load(counts)
    log = tiltlog.load(counts, unit={"encoder": "counts:4096"})
    assert np.ptp(log.encoder_deg) == pytest.approx(np.ptp(rec().reference_deg[:log.n_samples]), rel=0.05)


def test_a_rate_far_from_the_channels_own_warns(tmp_path):
    path = tmp_path / "r.csv"
    write_csv(path, rec())
    (w,) = [w for w in tiltlog.load(path, rate=10.0).warnings if w.startswith("--rate")]
    assert "10x below" in w
    assert not [w for w in tiltlog.load(path, rate=150.0).warnings if w.startswith("--rate")]


def test_fuse_exits_2_on_a_failed_unit_check_with_the_fix_unless_forced(tmp_path):
    path = tmp_path / "lsb.csv"
    write_csv(path, rec(), gyro_as="lsb:131")
    res = CliRunner().invoke(cli, ["fuse", str(path), "--method", "cf", "--delay", "10"])
    assert res.exit_code == 2 and "--unit gyro=lsb:131" in res.stderr and "Traceback" not in res.output
    res = CliRunner().invoke(cli, ["fuse", str(path), "--method", "cf", "--delay", "10", "--force"])
    assert res.exit_code == 0 and "--unit gyro=lsb:131" in res.stderr
    res = CliRunner().invoke(cli, ["fuse", str(path), "--method", "cf", "--delay", "10", "--unit", "gyro=lsb:131",
                                   "--json"])
    assert res.exit_code == 0 and '"findings": []' in res.stdout


@pytest.mark.slow
def test_a_12_s_log_gives_no_gain_warning(tmp_path):
    from tiltlog.sysid.identify import identify

    short = tmp_path / "short.csv"
    write_csv(short, record(2, Rig(duration_s=12.0)))
    ident = identify(tiltlog.load(short))
    assert not [f for f in ident.findings if f.code == "tilt.gain"] and not _fixes(ident.warnings)


@pytest.mark.slow
def test_the_gyro_scale_interval_covers_the_truth_on_stepped_irregular_references():
    # seeds apart from the 50 the floor was set on (1000-1049): these are held out
    hits, n = 0, 50
    for s in range(n):
        rng = np.random.default_rng(5000 + s)
        true = float(rng.choice([1.0, 0.9, 0.92, 1.05, 0.97]))
        rig = Rig(reference="mocap", gyro_scale=true, swing_hz=rng.uniform(0.4, 1.5),
                  amplitude_deg=rng.uniform(10, 45), duration_s=float(rng.choice([30, 60, 120])),
                  mocap_latency_s=rng.uniform(0.0, 0.03))
        g = estimate_gyro_scale(to_log(record(7000 + s, rig)), rig.gyro_lag_s)
        hits += g.interval[0] <= true <= g.interval[1]
    assert hits / n >= 0.85, hits
