"""report.html: the packed series round-trip, the size bound, the page's content -- and the page in a real browser.

The browser tests open the page from disk in Debian's headless Chromium (``.ci/run`` installs it when
absent) through a small DevTools-protocol client over a pipe (``tests/browser_cdp.py``): no console
error, every plot drawn, a zoom to 2 s shows that window's samples, a screenshot. They are skipped,
saying so, only where no Chromium is installed.
"""

import json
import math
import os
import re
import shutil
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

import tiltlog
from tiltlog.render.html_data import FULL_SAMPLES, QUANTUM, decode, encode, minmax_pairs, pack_log

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"
SWING = SAMPLES / "swing.csv"


def test_encode_decode_round_trip_with_gaps_and_quantum():
    rng = np.random.default_rng(3)
    y = np.cumsum(rng.normal(0, 0.05, 50_000)) + 30.0
    y[100:130] = np.nan
    y[0] = np.nan
    text, q, runs = encode(y)
    assert q == QUANTUM and runs == ((0, 1), (100, 30))
    back = decode(text, q, runs)
    ok = ~np.isnan(y)
    np.testing.assert_array_equal(np.isnan(back), ~ok)
    np.testing.assert_allclose(back[ok], y[ok], atol=QUANTUM / 2 + 1e-9)
    # a huge drifting series gets a coarser quantum instead of overflowing an int32 step
    big = np.linspace(0, 1e6, 1000)
    text, q, _ = encode(big)
    assert q > QUANTUM and np.allclose(decode(text, q), big, atol=q)


def test_minmax_pairs_keep_each_buckets_extremes_in_time_order():
    y = np.array([0.0, 5.0, -1.0, 2.0, 9.0, 3.0, -4.0])           # buckets of 3: [0,5,-1], [2,9,3], [-4]
    np.testing.assert_array_equal(minmax_pairs(y, 3), [5.0, -1.0, 2.0, 9.0, -4.0, -4.0])
    np.testing.assert_array_equal(minmax_pairs(y, 3, minus=np.ones(7)), [4.0, -2.0, 1.0, 8.0, -5.0, -5.0])
    z = y.copy()
    z[4] = np.nan
    assert np.isnan(minmax_pairs(z, 3)[2:4]).all()


def test_a_long_log_keeps_the_finest_envelope_that_fits_and_a_short_one_every_sample():
    rng = np.random.default_rng(5)
    n = 2 * FULL_SAMPLES
    base = np.cumsum(rng.normal(0, 0.02, n))
    arrays = {f"s{i}": (base + rng.normal(0, 0.3, n), None) for i in range(3)}
    looks = {k: {"label": k, "color": "#000", "dash": (), "width": 1.0, "panel": "angle", "shown": True}
             for k in arrays}
    kw = {"t0_s": 0.0, "dt_s": 1e-3, "panels": [("angle", "a")], "window_s": (2.0, n * 1e-3)}
    full = pack_log(arrays, looks, budget_bytes=10**9, **kw)
    assert full.bucket == 1 and full.resolution_words == "every sample of the log"
    budget = full.n_bytes // 5
    small = pack_log(arrays, looks, budget_bytes=budget, **kw)
    assert small.n_bytes <= budget and small.bucket > 1 and small.bucket & (small.bucket - 1) == 0
    assert f"envelope of {small.bucket} samples" in small.resolution_words
    coarser = pack_log(arrays, looks, budget_bytes=budget, **{**kw, "dt_s": 1e-3})
    assert coarser.bucket == small.bucket
    # half the bucket would not have fitted (the finest that does)
    s = small.series[0]
    env = decode(s.data, s.quantum, s.nan_runs)
    np.testing.assert_allclose(env, minmax_pairs(arrays["s0"][0], small.bucket), atol=QUANTUM)
    # every sample is kept up to FULL_SAMPLES whatever the budget
    short = {k: (y[:FULL_SAMPLES], None) for k, (y, _) in arrays.items()}
    assert pack_log(short, looks, budget_bytes=1, **kw).bucket == 1


@pytest.fixture(scope="module")
def swing_report(tmp_path_factory):
    from click.testing import CliRunner

    from tiltlog.cli import cli

    out = tmp_path_factory.mktemp("rep") / "swing"
    res = CliRunner().invoke(cli, ["report", str(SWING), "-o", str(out)], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    return out


def test_report_writes_one_self_contained_page(swing_report):
    page = (swing_report / "report.html").read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>")
    # self-contained: nothing fetched -- no src / href to another file or host, the figures inlined
    assert not re.search(r'(src|href)="(?!data:|#)', page)
    assert "https://" not in page.replace("https://github.com/leeoniya/uPlot", "")
    md = (swing_report / "report.md").read_text(encoding="utf-8")
    n_figs = len(re.findall(r"!\[", md))
    assert n_figs >= 5 and page.count('src="data:image/png;base64,') == n_figs
    # the tables and the identification with its intervals
    assert page.count("<table>") == len(re.findall(r"^\|---", md, re.M)) >= 3
    assert "90 % interval" in page and "pure delay" in page
    data = json.loads(re.search(r'<script type="application/json" id="tiltlog-data">(.*?)</script>', page,
                                re.S).group(1).replace("<\\/", "</"))
    (log,) = data["logs"]
    assert log["bucket"] == 1 and log["n_samples"] == 6000
    assert [p[0] for p in log["panels"]] == ["angle", "error", "bias"]
    metrics = json.loads((swing_report / "metrics.json").read_text())
    assert "report.html" in metrics["files"]
    assert "report.html" in md


def test_no_html_writes_no_page(tmp_path):
    from click.testing import CliRunner

    from tiltlog.cli import cli

    out = tmp_path / "r"
    res = CliRunner().invoke(cli, ["report", str(SWING), "-o", str(out), "--no-html", "--methods", "kf"],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert not (out / "report.html").exists() and "report.html" not in (out / "report.md").read_text()


@pytest.mark.slow
def test_the_page_of_a_1h_1khz_log_stays_under_20_mb():
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from bench_fuse import synthetic_log

    from tiltlog.render.html import log_series, render_html

    log, _ = synthetic_log(3600.0, 1000.0, 75.0, seed=13)
    a = tiltlog.analyse(log)
    packed = log_series(a)
    page = render_html("# tiltlog report\n\n## x\n\n### Figures\n", [{}], {}, [packed], ["x"])
    assert len(page.encode()) + 2_000_000 <= 20_000_000         # room for the PNG figures (~1.5 MB)
    assert packed.bucket > 1 and f"envelope of {packed.bucket} samples" in page


# --- in a real browser -----------------------------------------------------------------------------------

def _chromium():
    from browser_cdp import find_chromium

    path = find_chromium()
    if path is None:
        pytest.skip("Chromium is not installed here (Debian: apt-get install chromium; .ci/run installs it)")
    return path


@pytest.mark.slow
def test_the_page_in_headless_chromium(swing_report, tmp_path):
    from browser_cdp import Browser

    analysis = tiltlog.analyse(tiltlog.load(SWING))
    log = analysis.log
    with Browser(_chromium()) as b:
        b.open(swing_report / "report.html")
        b.wait_for("window.tiltlogPage && (window.tiltlogPage.ready || window.tiltlogPage.failed)", 120)
        assert b.evaluate("window.tiltlogPage.failed") is None
        # every figure decoded, every plot drawn (a canvas with ink on it)
        imgs = b.evaluate("Array.from(document.images).map(i => i.complete && i.naturalWidth > 0)")
        assert len(imgs) >= 5 and all(imgs)
        ink = b.evaluate("""Array.from(document.querySelectorAll('section.zoom canvas')).map(c => {
            const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; let n = 0;
            for (let i = 3; i < d.length; i += 4) if (d[i] > 0) n++; return [c.width, c.height, n]; })""")
        assert len(ink) == 3 and all(w > 300 and h > 100 and n > 2000 for w, h, n in ink)
        # zoom to a 2 s window: each plot shows that window's samples, every one of them
        t0 = 30.0
        b.evaluate(f"window.tiltlogPage.zoom(0, {t0}, {t0 + 2})")
        for k, keys in enumerate((("encoder", "tilt", "model"), ("err:model",), ("bias:model",))):
            shown = b.evaluate(f"window.tiltlogPage.shown(0, {k})")
            assert shown["bucket"] == 1 and shown["view"] == pytest.approx([t0, t0 + 2])
            x = np.array(shown["x"])
            i = np.round((x - log.t_s[0]) * log.sample_rate_hz).astype(int)
            inside = (x >= t0) & (x <= t0 + 2)
            assert inside.sum() == pytest.approx(2 * log.sample_rate_hz, abs=1)        # 200 samples at 100 Hz
            assert np.all(np.diff(i) == 1)                                              # none skipped
            np.testing.assert_allclose(x, log.t_s[i], atol=1e-9)
            for key in keys:
                y = np.array([np.nan if v is None else v for v in shown["series"][key]])
                if key.startswith("err:"):
                    want = analysis.results["model"].estimate.theta_deg[i] - log.encoder_deg[i]
                elif key.startswith("bias:"):
                    want = analysis.results["model"].estimate.bias_dps[i]
                else:
                    want = {"encoder": log.encoder_deg, "tilt": log.tilt_deg}.get(key, None)
                    want = (analysis.results[key].estimate.theta_deg if want is None else want)[i]
                np.testing.assert_allclose(y, want, atol=2 * QUANTUM)
        shot = b.screenshot(tmp_path / "report.png")
        assert shot.stat().st_size > 50_000
        keep = os.environ.get("TILTLOG_SCREENSHOT_DIR")
        if keep:
            shutil.copy(shot, Path(keep) / "report_html_swing.png")
        assert b.console_errors() == []
