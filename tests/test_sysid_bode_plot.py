"""The Bode figure, tested by structure under Agg (not by pixels)."""

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

from sysid_sim import simulate_log
from tiltlog.report.bode_plot import plot_bode
from tiltlog.sysid.identify import identify
from tiltlog.sysid.model import SensorModel


@pytest.fixture(scope="module")
def ident():
    log, _ = simulate_log(41, SensorModel("first_order", delay_s=0.05, tau_s=0.3), rate_hz=100, duration_s=90)
    return identify(log)


def test_bode_figure_structure(ident, tmp_path):
    fig = plot_bode(ident)
    ax_mag, ax_ph = fig.axes[:2]
    assert ax_mag.get_ylabel() == "|H| (dB)" and ax_ph.get_ylabel() == "phase (deg)"
    assert ax_ph.get_xlabel() == "frequency (Hz)" and ax_mag.get_xscale() == "log"
    labels = [t.get_text() for t in ax_mag.get_legend().get_texts()]
    assert any(l.startswith("measured") for l in labels)
    assert any("first-order fit" in l for l in labels)
    assert any(l.startswith("-3 dB at") for l in labels)
    marker = [l for l in ax_mag.lines if l.get_label().startswith("-3 dB")][0]
    assert marker.get_xdata()[0] == pytest.approx(ident.bandwidth_hz)
    assert any(a.get_label() == "coherence" or a.get_ylabel() == "coherence" for a in fig.axes[2:])
    # the measured points carry the coherence as colour
    coh = ax_mag.collections[0].get_array()
    assert np.all((coh >= 0) & (coh <= 1))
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
