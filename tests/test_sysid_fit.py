"""Model fit on exact responses: scipy.signal.freqs as the oracle for the first/second-order lags."""

import numpy as np
import pytest
from scipy import signal

from tiltlog.errors import NotIdentifiable
from tiltlog.sysid.fit import fit_sensor_model, significant_coherence
from tiltlog.sysid.frequency import FrequencyResponse
from tiltlog.sysid.model import SensorModel


def _response(H, f):
    return FrequencyResponse(f_hz=f, H=H, coherence=np.full(f.size, 0.99), sigma=np.full(f.size, 1e-3),
                             n_segments=50, reference="encoder", rate_hz=100.0)


F = np.linspace(0.05, 8.0, 320)


def test_first_order_recovered_from_scipy_freqs():
    tau, d = 0.4, 0.057
    _, h = signal.freqs([1.0], [tau, 1.0], worN=2 * np.pi * F)
    fit = fit_sensor_model(_response(h * np.exp(-2j * np.pi * F * d), F), np.ones(F.size, bool))
    assert fit.model.kind == "first_order"
    np.testing.assert_allclose([fit.model.tau_s, fit.model.delay_s, fit.gain], [tau, d, 1.0], rtol=1e-6)


def test_second_order_recovered_from_scipy_freqs():
    f0, z, d = 1.3, 0.55, 0.021
    w0 = 2 * np.pi * f0
    _, h = signal.freqs([w0**2], [1.0, 2 * z * w0, w0**2], worN=2 * np.pi * F)
    fit = fit_sensor_model(_response(0.97 * h * np.exp(-2j * np.pi * F * d), F), np.ones(F.size, bool))
    assert fit.model.kind == "second_order"
    np.testing.assert_allclose([fit.model.f0_hz, fit.model.zeta, fit.model.delay_s, fit.gain],
                               [f0, z, d, 0.97], rtol=1e-6)


def test_moving_average_recovered_and_delay_phase_wraps_many_times():
    m = SensorModel("moving_average", delay_s=0.9, window_s=0.6)  # phase wraps ~8 turns over the band
    fit = fit_sensor_model(_response(m.response(F), F), np.ones(F.size, bool), delay_guess_s=1.1)
    assert fit.model.kind == "moving_average"
    np.testing.assert_allclose([fit.model.window_s, fit.model.delay_s], [0.6, 0.9], rtol=1e-6)
    assert set(fit.candidates) == {"none", "first_order", "second_order", "moving_average"}
    assert fit.candidates["moving_average"][2] == min(v[2] for v in fit.candidates.values())


def test_held_tilt_magnitude_is_part_of_the_curve():
    m = SensorModel("first_order", delay_s=0.05, tau_s=0.2)
    hold = 1 / 25
    H = m.response(F) * np.sinc(F * hold)
    fit = fit_sensor_model(_response(H, F), np.ones(F.size, bool), hold_s=hold)
    np.testing.assert_allclose(fit.model.tau_s, 0.2, rtol=1e-6)
    np.testing.assert_allclose(fit.predicted(F), H, rtol=1e-6)


def test_too_few_coherent_bins_raise():
    resp = _response(np.ones(F.size, complex), F)
    with pytest.raises(NotIdentifiable, match="too little band"):
        fit_sensor_model(resp, np.arange(F.size) < 5)


def test_significant_coherence_is_the_false_alarm_level():
    # unrelated signals: P(coh > x) = (1 - x)^(n - 1)
    x = significant_coherence(9, false_alarm=1e-3)
    assert (1 - x) ** 8 == pytest.approx(1e-3)
    assert significant_coherence(1000) == 0.2
