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


def test_comparison_draws_every_method_marks_the_zoom_and_clips_the_gyro(analysis):
    fig = plot_comparison(analysis)
    over, zoom = fig.axes
    fused = ["cf", "kf", "mkf", "paper", "horizon", "model"]
    for a in (over, zoom):
        labels = _labels(a)
        assert [l for l in labels if l in fused] == fused
        assert a.get_xlabel() == "time [s]" and a.get_ylabel() == "angle [deg]"
    # the zoom window is shaded on the overview and is the zoom panel's x range
    sl = zoom_window(analysis)
    t = analysis.log.t_s
    spans = [p for p in over.patches]
    assert len(spans) == 1
    x0, x1 = spans[0].get_x(), spans[0].get_x() + spans[0].get_width()
    assert (x0, x1) == pytest.approx((t[sl.start], t[sl.stop - 1]))
    assert zoom.get_xlim() == pytest.approx((t[sl.start], t[sl.stop - 1]))
    # the zoom is scaled to the encoder and the estimates; the drifting gyro leaves it (clipped)
    enc = analysis.log.encoder_deg[sl]
    lo, hi = zoom.get_ylim()
    span = np.ptp(enc)
    assert lo < enc.min() and hi > enc.max() and hi - lo < 2.0 * span
    gyro = analysis.results["gyro"].estimate.theta_deg[sl]
    assert gyro.max() > hi or gyro.min() < lo
    assert any("clipped" in l for l in _labels(zoom))


def test_comparison_honours_methods(analysis):
    fig = plot_comparison(analysis, methods=["paper"])
    labels = _labels(fig.axes[1])
    assert "paper" in labels and "model" not in labels and "cf" not in labels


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


def test_errors_share_one_scale_and_labels_clear_the_warm_up(analysis):
    fig = plot_errors(analysis)
    axes = fig.axes
    assert len(axes) == len([m for m in analysis.results if m != "gyro"])
    lims = {a.get_ylim() for a in axes}
    assert len(lims) == 1                                      # one common scale
    assert all(a.get_ylabel() == "error [deg]" for a in axes)
    for a in axes:
        (text,) = a.texts
        assert "RMS" in text.get_text() and text.get_ha() == "right"
        x_axes = text.get_position()[0]
        x_data = a.get_xlim()[0] + x_axes * (a.get_xlim()[1] - a.get_xlim()[0])
        assert x_data > analysis.window.start_s + 0.5 * (a.get_xlim()[1] - a.get_xlim()[0])  # right half
    # the good methods set the scale: model's largest error fills a visible part of it
    lim = axes[0].get_ylim()[1]
    model = analysis.results["model"]
    assert model.errors.max_deg < lim <= 5.5 * max(r.errors.max_deg for m, r in analysis.results.items()
                                                  if m != "gyro" and r.errors.rms_deg <= 5 * model.errors.rms_deg)
    tilt_text = [a.texts[0].get_text() for a in axes if a.texts[0].get_text().startswith("tilt")][0]
    assert "clipped" in tilt_text


def test_gyro_bias_figure(analysis):
    fig = plot_gyro_bias(analysis)
    (ax,) = fig.axes
    labels = _labels(ax)
    with_bias = [m for m, r in analysis.results.items() if r.estimate.bias_dps is not None]
    assert [l for l in labels if l in with_bias] == with_bias and "cf" not in labels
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
