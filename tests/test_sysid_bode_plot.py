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
    from tiltlog.render.bode_data import COHERENCE_HOLDS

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
    # axes limited to the excited band: up to twice its top
    r = ident.fit.response
    lo, hi = ident.excited_band_hz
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
    # the magnitude and phase limits come from inside the excited band: the bins outside are faint, clipped
    from tiltlog.render.bode_data import bode_spec

    spec = bode_spec(ident)
    inside = spec.inside & (spec.coherence >= COHERENCE_HOLDS)
    assert spec.band_hz == (lo, hi)
    assert np.all(spec.mag_meas_db[inside] >= spec.mag_ylim_db[0])
    assert np.all(spec.mag_meas_db[inside] <= spec.mag_ylim_db[1])
    assert ax_mag.get_ylim() == pytest.approx(spec.mag_ylim_db)
    for a in (ax_mag, ax_ph):
        y0, y1 = a.get_ylim()
        for c in a.collections:
            off = np.asarray(c.get_offsets())
            if off.size:
                assert np.all((off[:, 1] >= y0 - 1e-9) & (off[:, 1] <= y1 + 1e-9))   # drawn, never off the axes
    faint = [c for c in ax_mag.collections if c.get_alpha() is not None and c.get_alpha() < 0.5]
    assert (~spec.inside).any() and faint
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


def test_moving_average_phase_breaks_at_its_zeros_and_low_bins_get_a_note():
    """A moving average's response changes sign at k / W: the phase line is broken there (no vertical stroke
    that reads as a wrap), and a note says why; low bins that sit off the fit get a note of their own."""
    from tiltlog.render.bode_data import bode_spec, low_bin_note

    log, _ = simulate_log(7, SensorModel("moving_average", delay_s=0.2, window_s=0.6), rate_hz=100, duration_s=120)
    spec = bode_spec(identify(log))
    ph = spec.ph_model_deg
    ok = np.isfinite(ph)
    assert (~ok).any()                                             # broken somewhere
    jumps = np.abs(np.diff(ph))
    assert np.nanmax(jumps) < 90                                   # no drawn stroke across a step
    assert any("response changes sign at" in n and "not a wrap" in n for n in spec.notes)
    # the low-bin note: the lowest coherent bins 3-4 dB under the fit
    f = np.array([0.1, 0.2, 0.3, 0.4])
    note = low_bin_note(f, np.array([-3.5, -4.0, -0.5, -1.0]), np.zeros(4), np.array([0.95, 0.97, 0.99, 0.9]),
                        np.ones(4, bool))
    assert note.startswith("Note: the lowest 2 bins (0.1-0.2 Hz) lie 3.5-4.0 dB under the fit")
    assert low_bin_note(f, np.zeros(4), np.zeros(4), np.ones(4), np.ones(4, bool)) is None
