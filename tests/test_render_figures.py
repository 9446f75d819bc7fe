"""The report's figures and files, tested by structure under Agg (not pixels): scales, limits, lines, labels."""

import json
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from click.testing import CliRunner

import tiltlog
from tiltlog.cli import cli
from tiltlog.render.figure_data import zoom_window
from tiltlog.render.figures import plot_comparison, plot_errors, plot_gyro_bias
from tiltlog.render.schema import SCHEMA_VERSION, load_schema, schema_text, validate
from tiltlog.render.write import figure_makers, render_figure

SWING = Path(__file__).resolve().parents[1] / "sample_logs" / "swing.csv"


@pytest.fixture(scope="module")
def analysis():
    return tiltlog.analyse(tiltlog.load(SWING))


def _labels(ax):
    return [l.get_label() for l in ax.lines if not l.get_label().startswith("_")]


def test_comparison_draws_the_best_methods_apart_and_the_rest_in_small_panels(analysis):
    from tiltlog.render.figure_data import best_methods, line_styles

    fig = plot_comparison(analysis)
    fused = ["cf", "kf", "mkf", "paper", "horizon", "model"]
    best = best_methods(analysis)
    assert 2 <= len(best) <= 3 and best[0] == analysis.recommended
    rms = {m: analysis.results[m].errors.rms_deg for m in fused}
    assert all(rms[m] <= 3 * min(rms.values()) for m in best[2:])
    over, zoom, *small = fig.axes
    for a in (over, zoom):
        labels = _labels(a)
        assert labels[:2] == ["encoder", "tilt"] and [l.split(" ")[0] for l in labels[2:]] == best
        assert a.get_xlabel() == "time [s]" and a.get_ylabel() == "angle [deg]"
        # each best method: its own hue AND its own dash pattern (apart in grey-scale, for colour-blind readers)
        drawn = [l for l in a.lines if l.get_label().split(" ")[0] in best]
        assert len({matplotlib.colors.to_hex(l.get_color()) for l in drawn}) == len(best)
        assert not any("gyro" in l for l in labels)             # the drifting gyro has its own figure
    from tiltlog.render.figure_data import comparison_figure

    for panel in comparison_figure(analysis).panels:
        assert len({str(l.ls) for l in panel.lines if l.label.split(" ")[0] in best}) == len(best)
    # every method has a hue and a dash pattern of its own, the same in every figure: any two stay apart
    styles = line_styles(analysis)
    looks = [styles[m] for m in fused]
    assert len({matplotlib.colors.to_hex(s.color) for s in looks}) == len(fused)
    assert len({str(s.ls) for s in looks}) == len(fused)
    assert all(styles[m].lw > styles[o].lw for m in best for o in fused if o not in best)
    # every other method: one small panel each, in the zoom, against the encoder
    rest = [m for m in fused if m not in best]
    assert [a.get_title().split(" ")[0] for a in small] == rest
    sl = zoom_window(analysis)
    t = analysis.log.t_s
    for a in small:
        assert a.get_xlim() == pytest.approx((t[sl.start], t[sl.stop - 1]))
        assert len(a.lines) == 2
    # the zoom window is shaded on the overview and is the zoom panel's x range
    spans = [p for p in over.patches]
    assert len(spans) == 1
    x0, x1 = spans[0].get_x(), spans[0].get_x() + spans[0].get_width()
    assert (x0, x1) == pytest.approx((t[sl.start], t[sl.stop - 1]))
    assert zoom.get_xlim() == pytest.approx((t[sl.start], t[sl.stop - 1]))
    enc = analysis.log.encoder_deg[sl]
    lo, hi = zoom.get_ylim()
    assert lo < enc.min() and hi > enc.max() and hi - lo < 2.0 * np.ptp(enc)
    assert not fig.texts                                        # no banner: the channel checks passed


def test_comparison_honours_methods(analysis):
    fig = plot_comparison(analysis, methods=["paper"])
    labels = _labels(fig.axes[1])
    assert any(l.startswith("paper") for l in labels) and not any(l.startswith(("model", "cf")) for l in labels)
    assert len(fig.axes) == 2


def test_a_failed_channel_check_puts_a_banner_on_every_figure():
    """A gyro read in rad/s as deg/s fails the unit check: every figure of the report says so across its top."""
    from dataclasses import replace

    from tiltlog.render.write import figure_makers

    log = tiltlog.load(SWING)
    bad = replace(log, gyro_dps=log.gyro_dps / 57.29578)
    a = tiltlog.analyse(bad)
    assert a.gyro_check.unit_problems
    makers = figure_makers(a)
    assert set(makers) >= {"delay", "gyro_drift", "comparison", "errors"}
    for key, make in makers.items():
        fig = make()
        texts = [t.get_text() for t in fig.texts]
        assert any(t.startswith("CHANNEL CHECK FAILED") for t in texts), key


def test_report_methods_option_reaches_the_figures(tmp_path):
    out = tmp_path / "rep"
    res = CliRunner().invoke(cli, ["report", str(SWING), "-o", str(out), "--methods", "kf", "--format", "svg"],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    svg = (out / "comparison.svg").read_text()
    assert svg.startswith("<?xml") and "<svg" in svg
    md = (out / "report.md").read_text()
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert links and all(not l.startswith("/") and (out / l).exists() for l in links)  # relative, all there
    assert "gyro_bias.svg" in links and not list(out.glob("*.png"))
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["logs"][0]["methods"]) == {"tilt", "gyro", "kf"}
    assert validate(metrics) == []


def test_errors_each_on_a_scale_that_shows_it_no_clipped_panels(analysis):
    from tiltlog.render.figure_data import COMMON_SCALE_FACTOR

    fig = plot_errors(analysis)
    axes = fig.axes
    methods = [m for m in analysis.results if m != "gyro"]
    assert len(axes) == len(methods)
    res = analysis.results
    best = min(res[m].errors.rms_deg for m in methods)
    common = [m for m in methods if res[m].errors.rms_deg <= COMMON_SCALE_FACTOR * best]
    assert common and "tilt" not in common and len(common) < len(methods)
    w = analysis.window
    lims = {}
    for a, m in zip(axes, methods):
        (text,) = a.texts
        assert text.get_text().startswith(f"{m}: RMS") and text.get_ha() == "right"
        x_axes = text.get_position()[0]
        x_data = a.get_xlim()[0] + x_axes * (a.get_xlim()[1] - a.get_xlim()[0])
        assert x_data > w.start_s + 0.5 * (a.get_xlim()[1] - a.get_xlim()[0])  # right half
        lims[m] = a.get_ylim()[1]
        # no clipped-bar panel: the evaluated error lies inside the axes, and fills a visible part of it
        (line,) = a.lines[:1]
        e = res[m].errors.max_deg
        assert e <= lims[m] and e >= 0.3 * lims[m] if m not in common else e <= lims[m]
        assert ("own scale" in text.get_text()) == (m not in common)
    assert len({lims[m] for m in common}) == 1                                  # one common scale
    assert lims["tilt"] > lims[common[0]]
    assert "clipped" not in " ".join(t.get_text() for a in axes for t in a.texts)


def test_a_start_up_transient_is_shaded_and_named_in_the_report(analysis, tmp_path):
    """An estimate that starts 20 deg off and decays over seconds: its first 10 % holds most of its error."""
    from dataclasses import replace

    from tiltlog.metrics import startup_transient
    from tiltlog.render.markdown import render_markdown

    log, w = analysis.log, analysis.window
    r = analysis.results["model"]
    t = log.t_s - w.start_s
    theta = r.estimate.theta_deg + np.where(t > -10, 20.0 * np.exp(-np.clip(t, 0, None) / 1.0), 0.0)
    hurt = replace(analysis, results={**analysis.results, "model": replace(r, estimate=replace(r.estimate, theta_deg=theta))})
    tr = startup_transient(theta, log.encoder_deg, w, 1.0 / log.sample_rate_hz)
    assert tr is not None and tr.fraction > 0.5 and tr.start_s == w.start_s
    assert tr.end_s == pytest.approx(w.start_s + 0.1 * (w.end_s - w.start_s), abs=0.05)
    assert startup_transient(r.estimate.theta_deg, log.encoder_deg, w, 1.0 / log.sample_rate_hz) is None
    fig = plot_errors(hurt)
    methods = [m for m in hurt.results if m != "gyro"]
    ax = fig.axes[methods.index("model")]
    assert "start-up transient" in ax.texts[0].get_text()
    assert len(ax.patches) == 2                            # warm-up and the transient
    md = render_markdown([hurt], ["x"], [{}])
    assert "**start-up transient** in `model`" in md and "first 10 % of the evaluation window" in md
    assert "start-up transient** in `paper`" not in md


def test_gyro_bias_figure(analysis):
    fig = plot_gyro_bias(analysis)
    (ax,) = fig.axes
    labels = _labels(ax)
    with_bias = [m for m, r in analysis.results.items() if r.estimate.bias_dps is not None]
    assert [m for l in labels for m in l.split(" (")[0].split(" = ") if m in with_bias] == with_bias
    assert "cf" not in labels
    ident = [l for l in ax.lines if l.get_label().startswith("identified bias")]
    assert len(ident) == 1
    assert ident[0].get_ydata()[0] == pytest.approx(analysis.identification.gyro.bias_dps)
    assert ax.get_ylabel() == "gyro bias [deg/s]" and ax.get_xlabel() == "time [s]"
    lo, hi = ax.get_ylim()
    assert lo < analysis.identification.gyro.bias_dps < hi
    assert "gyro_bias" in figure_makers(analysis)


@pytest.mark.parametrize("fmt, magic", [("png", b"\x89PNG"), ("svg", b"<?xml"), ("pdf", b"%PDF")])
def test_formats_are_reproducible(analysis, fmt, magic):
    make = figure_makers(analysis)["gyro_bias"]
    a, b = render_figure(make(), fmt), render_figure(make(), fmt)
    assert a.startswith(magic) and a == b


def test_schema_is_shipped_printed_and_versioned(tmp_path):
    schema = load_schema()
    assert schema["properties"]["schema_version"]["const"] == SCHEMA_VERSION == 2
    res = CliRunner().invoke(cli, ["report", "--schema"], catch_exceptions=False)
    assert res.exit_code == 0 and json.loads(res.output) == schema and res.output == schema_text()


def test_validator_catches_what_breaks_the_schema():
    good = {"schema_version": SCHEMA_VERSION, "logs": []}
    assert validate(good) == []
    assert validate({"logs": []}) == ["$: missing key 'schema_version'"]
    bad = {"schema_version": SCHEMA_VERSION, "logs": [{"log": "x", "identify": {}, "window_s": [1.0], "has_encoder": "yes",
                                          "methods": {"kf": {"rms_deg": "1"}}, "recommended": "kf",
                                          "recommended_reason": ""}]}
    errs = validate(bad)
    assert any("window_s: 1 items" in e for e in errs)
    assert any("has_encoder: str is not boolean" in e for e in errs)
    assert any("methods.kf.rms_deg: str is not number or null" in e for e in errs)
    assert any("methods.kf: missing key 'max_deg'" in e for e in errs)


FAST = SWING.parent / "fast.csv"


def test_delay_figure_zooms_where_the_sensor_follows_and_its_legend_covers_no_data():
    """On the fast log the fastest motion (1.5 Hz) lies above the tilt sensor's 0.74 Hz bandwidth: there the
    tilt barely moves and no shift lines it up. The delay figure zooms where the sensor moves most instead."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from tiltlog.render.figure_data import delay_window
    from tiltlog.render.figures import plot_delay

    a = tiltlog.analyse(tiltlog.load(FAST), methods=["kf"])
    n = a.identified.group_delay_samples(a.log.sample_rate_hz)

    def agreement(sl):
        moved = a.log.tilt_deg[sl.start + n: sl.stop + n]
        return np.corrcoef(moved, a.log.encoder_deg[sl.start: sl.start + moved.size])[0, 1]

    zoom, dwin = zoom_window(a), delay_window(a)
    assert agreement(zoom) < 0.7 < 0.9 < agreement(dwin)
    fig = plot_delay(a)
    (ax,) = fig.axes
    t = a.log.t_s
    assert ax.lines[0].get_xdata()[0] == pytest.approx(t[dwin.start])
    assert ax.lines[0].get_xdata()[-1] == pytest.approx(t[dwin.stop - 1])
    assert _labels(ax) == ["encoder", "tilt", f"tilt moved back by the group delay ({1e3 * a.identified.group_delay_s:.0f} ms)"]
    assert ax.get_legend() is None and len(fig.legends) == 1
    renderer = FigureCanvasAgg(fig).get_renderer()
    leg, box = fig.legends[0].get_window_extent(renderer), ax.get_tightbbox(renderer)
    assert leg.y1 < box.y0                                  # under the axes and their time label
    assert leg.x0 >= 0 and leg.x1 <= fig.bbox.x1


def test_gyro_drift_legend_is_under_the_axes(analysis):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from tiltlog.render.figures import plot_gyro_drift

    fig = plot_gyro_drift(analysis)
    (ax,) = fig.axes
    assert ax.get_legend() is None and [t.get_text() for t in fig.legends[0].get_texts()] == [
        "encoder", "integrated gyro - encoder (drift)", "integrated gyro"]
    renderer = FigureCanvasAgg(fig).get_renderer()
    assert fig.legends[0].get_window_extent(renderer).y1 < ax.get_tightbbox(renderer).y0


def test_gyro_bias_draws_identical_estimates_once_labelled_together(analysis):
    """At N = 0 mkf is kf: one curve, labelled "kf = mkf (identical)", not two lines one hidden under the other."""
    from dataclasses import replace

    r = analysis.results
    same = replace(r["mkf"], estimate=replace(r["mkf"].estimate, bias_dps=r["kf"].estimate.bias_dps.copy()))
    a = replace(analysis, results={**r, "mkf": same})
    (ax,) = plot_gyro_bias(a).axes
    labels = _labels(ax)
    assert "kf = mkf (identical)" in labels and "mkf" not in labels and "kf" not in labels
    styles = {(l.get_color(), l.get_linestyle()) for l in ax.lines if not l.get_label().startswith(("_", "identified"))}
    assert len(styles) == len(labels) - 1                # each curve its own look


def test_rates_in_words_and_in_the_delay_title():
    from tiltlog.render.words import rate_text

    assert rate_text(99.9989) == "100 Hz" and rate_text(2000 / 7) == "285.7 Hz" and rate_text(75.0) == "75 Hz"
    assert rate_text(0.5) == "0.5 Hz"
    from tiltlog.render.figure_data import delay_figure

    a = tiltlog.analyse(tiltlog.load(SWING), methods=["kf"])
    assert "samples at 100 Hz)" in delay_figure(a).panels[0].title


def test_bandwidth_is_never_a_figure_from_beyond_the_excited_band():
    """A crossing above the band the motion excites is no measurement: ">= band top" at most, and the headline follows."""
    import math

    from tiltlog.metrics import _crossing

    f = np.linspace(0.1, 50, 500)
    mag = np.where(f < 40, 1.0, 0.5)                        # tracks to 40 Hz (a coherent vibration, say)
    coh = np.ones_like(f)
    free = _crossing(f, mag, coh, 0.5)
    assert not free.lower_bound and free.bandwidth_hz == pytest.approx(40, abs=0.2)
    held = _crossing(f, mag, coh, 0.5, band_top_hz=1.7)
    assert held.lower_bound and 1.7 <= held.bandwidth_hz <= 1.8 and held.band_top_hz == held.bandwidth_hz
    inside = _crossing(f, np.where(f < 1.0, 1.0, 0.5), coh, 0.5, band_top_hz=1.7)
    assert not inside.lower_bound and inside.bandwidth_hz < 1.0 + 0.1
    # on the shipped logs: every reported bandwidth lies inside the identification's excited band
    for name in ("swing.csv", "fast.csv"):
        a = tiltlog.analyse(tiltlog.load(SWING.parent / name))
        top = a.identification.excited_band_hz[1]
        for m, r in a.results.items():
            b = r.bandwidth
            if b is not None and math.isfinite(b.bandwidth_hz):
                assert b.bandwidth_hz <= top * 1.2, (name, m, b)      # within one Welch bin of the top
