"""Gyro check: bias (rest, whole log), saturation, sign and unit warnings naming the --unit fix."""

import numpy as np
import pytest

from sysid_sim import simulate_log
from tiltlog.sysid.gyro import check_gyro, unit_warning
from tiltlog.sysid.identify import identify
from tiltlog.sysid.model import SensorModel
from tiltlog.sysid.signals import prepare

FO = SensorModel("first_order", delay_s=0.05, tau_s=0.3)


def test_bias_from_encoder_and_from_rest():
    log, truth = simulate_log(31, FO, rate_hz=200, duration_s=120, gyro_bias_dps=-0.7)
    g = check_gyro(prepare(log))
    assert g.bias_source == "encoder"
    assert g.bias_dps == pytest.approx(-0.7, abs=0.01)
    assert g.bias_rest_dps == pytest.approx(-0.7, abs=0.02)
    assert 0.05 < g.rest_fraction < 0.3  # 8 s rests at start, middle and end of 120 s, minus the edges
    assert g.sign_ok and g.unit_ratio == pytest.approx(1.0, abs=0.02)
    assert g.warnings == ()


def test_bias_from_rest_without_encoder():
    log, truth = simulate_log(32, FO, rate_hz=200, duration_s=120, gyro_bias_dps=2.0, encoder=False)
    g = check_gyro(prepare(log), tilt_gain=1.0)
    assert g.bias_source == "rest" and g.bias_dps == pytest.approx(2.0, abs=0.02)


def test_saturation_is_found_and_bias_still_right():
    log, truth = simulate_log(33, FO, rate_hz=500, duration_s=120, gyro_clip_dps=75.0, loud=(0.2, 0.4, 3.0))
    g = check_gyro(prepare(log))
    assert g.saturation_dps == 75.0
    assert g.saturation_fraction == pytest.approx(truth.saturation_fraction, rel=1e-9)
    assert g.saturation_fraction > 0.005
    assert g.bias_dps == pytest.approx(truth.gyro_bias_dps, abs=0.02)
    assert any("saturates at 75 deg/s" in w for w in g.warnings)


@pytest.mark.parametrize(
    "sign, scale, fix",
    [(-1.0, 1.0, "--unit gyro=-deg/s"), (1.0, np.pi / 180, "--unit gyro=rad/s"),
     (1.0, 180 / np.pi, "--unit gyro=deg/s"), (-1.0, np.pi / 180, "--unit gyro=-rad/s")],
)
def test_sign_and_unit_mistakes_warn_with_the_fix(sign, scale, fix):
    log, _ = simulate_log(34, FO, rate_hz=100, duration_s=60, gyro_sign=sign, gyro_scale=scale)
    ident = identify(log)
    assert ident.gyro.sign_ok == (sign > 0)
    assert any(fix in w for w in ident.warnings), ident.warnings
    # a warning, not a correction: the fit against the encoder is unaffected
    assert ident.model.kind == "first_order"


def test_unit_warning_thresholds():
    assert unit_warning(1.02, True, "encoder") is None
    assert "scale factor" in unit_warning(0.5, True, "encoder")
    assert "57.3x less" in unit_warning(1 / 57.3, True, "encoder")
