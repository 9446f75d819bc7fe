"""The Bode figure, tested by structure under Agg (not by pixels)."""

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

from sysid_sim import simulate_log
from tiltlog.render.bode_plot import plot_bode
from tiltlog.sysid.identify import identify
from tiltlog.sysid.model import SensorModel


@pytest.fixture(scope="module")
def ident():
    log, _ = simulate_log(41, SensorModel("first_order", delay_s=0.05, tau_s=0.3), rate_hz=100, duration_s=90)
    return identify(log)


def test_bode_figure_structure(ident, tmp_path):
    from tiltlog.render.bode_data import COHERENCE_HOLDS, coherent_band

    fig = plot_bode(ident)
    ax_mag, ax_ph = fig.axes[:2]
    assert ax_mag.get_ylabel() == "magnitude [dB]" and ax_ph.get_ylabel() == "phase, pure delay removed [deg]"
    assert ax_ph.get_xlabel() == "frequency [Hz]" and ax_mag.get_xscale() == "log"
    labels = [t.get_text() for t in fig.legends[0].get_texts()]   # a figure legend, below the axes
    assert ax_mag.get_legend() is None
    assert any(l.startswith("measured: tilt sensor / encoder") for l in labels)
    fit_label = [l for l in labels if l.startswith("fit: ")][0]
    # in words with units, no code names
    assert "first-order lag, time constant" in fit_label and " ms" in fit_label and "_s=" not in fit_label
    assert any(l.startswith("-3 dB bandwidth") and l.endswith(" Hz") for l in labels)
    marker = [l for l in ax_mag.lines if l.get_label().startswith("-3 dB")][0]
    assert marker.get_xdata()[0] == pytest.approx(ident.bandwidth_hz)
    assert any(a.get_label() == "coherence" or a.get_ylabel() == "coherence" for a in fig.axes[2:])
    coh = ax_mag.collections[0].get_array()
    assert np.all((coh >= 0) & (coh <= 1))
    # axes limited to the excited band: up to twice the last coherent frequency
    r = ident.fit.response
    lo, hi = coherent_band(r.f_hz, r.coherence)
    assert ax_mag.get_xlim()[1] == pytest.approx(2 * hi)
    assert hi < 0.5 * r.f_hz[-1]
    # the fit: one solid line where coherence holds, one dashed beyond, in both panels
    for a in (ax_mag, ax_ph):
        fit_lines = [l for l in a.lines if l.get_color() == "C3" and l.get_linestyle() in ("-", "--")
                     and len(l.get_xdata()) > 10]
        assert sorted(l.get_linestyle() for l in fit_lines) == ["-", "--"]
        solid = [l for l in fit_lines if l.get_linestyle() == "-"][0]
        x = np.asarray(solid.get_xdata())[np.isfinite(np.asarray(solid.get_ydata(), dtype=float))]
        assert x.max() <= hi * 1.0001
        assert np.all(np.interp(x, r.f_hz, r.coherence) >= COHERENCE_HOLDS)
    # phase referred to the pure-delay line: no unwrapping to thousands of degrees
    ph = np.asarray([l for l in ax_ph.lines if l.get_linestyle() == "-" and l.get_color() == "C3"][0].get_ydata(),
                    dtype=float)
    assert np.nanmax(np.abs(ph)) < 360
    assert -400 < ax_ph.get_ylim()[0] and ax_ph.get_ylim()[1] < 400
    fig.savefig(tmp_path / "bode.png")
    assert (tmp_path / "bode.png").stat().st_size > 10_000


def test_bode_into_given_axes(ident):
    from matplotlib.figure import Figure

    fig = Figure()
    axes = fig.subplots(2, 1)
    assert plot_bode(ident, ax=axes) is fig


def test_bode_without_fit_raises(ident):
    from dataclasses import replace

    with pytest.raises(ValueError, match="no Bode fit"):
        plot_bode(replace(ident, fit=None))
