"""Volts -> m/s^2 with MMA7361L data-sheet numbers, axis selection, saturation."""

import numpy as np
import pytest

from ring_sensor_daq.conversion import (STANDARD_GRAVITY, AxisCalibration, ConversionConfig,
                                        ConversionError, Converter, accel_to_volts,
                                        nominal_sensitivity, volts_to_accel)

G = 9.80665   # standard gravity, exact by definition


def test_standard_gravity():
    assert STANDARD_GRAVITY == G


def test_datasheet_sensitivities():
    assert nominal_sensitivity(1.5) == pytest.approx(0.800)
    assert nominal_sensitivity(6.0) == pytest.approx(0.206)
    with pytest.raises(ConversionError, match='accel_range_g'):
        nominal_sensitivity(3.0)


def test_one_g_at_each_range():
    cal15 = AxisCalibration(1.65, 0.800)
    cal6 = AxisCalibration(1.65, 0.206)
    assert volts_to_accel(1.65, cal15) == pytest.approx(0.0, abs=1e-12)
    assert volts_to_accel(1.65 + 0.800, cal15) == pytest.approx(G, rel=1e-12)
    assert volts_to_accel(1.65 - 0.206, cal6) == pytest.approx(-G, rel=1e-12)
    v = np.linspace(0.0, 3.3, 7)
    np.testing.assert_allclose(accel_to_volts(volts_to_accel(v, cal6), cal6), v, atol=1e-12)


def test_per_axis_offset_and_sensitivity_and_axis_selection():
    cfg = ConversionConfig(axes=('x', 'z'), vibration_axis='z', accel_range_g=6.0,
                           calibration={'x': AxisCalibration(1.60, 0.200),
                                        'z': AxisCalibration(1.70, -0.210)},
                           adc_min=-10.0, adc_max=10.0)
    conv = Converter(cfg)
    volts = np.array([[1.60, 1.70], [1.80, 1.49]])
    # the device also delivers a y channel that is not selected: it must be ignored
    full = np.column_stack([volts[:, 0], [0.3, 0.3], volts[:, 1]])
    out = conv.convert(full, channel_axes=('x', 'y', 'z'))
    np.testing.assert_allclose(out.x, [0.0, G], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(out.z, [0.0, G], rtol=1e-6, atol=1e-6)   # negative sensitivity
    assert out.y.size == 0
    assert out.saturated_count == 0
    assert out.range_si == pytest.approx(6 * G)


def test_saturation_at_sensor_range_and_adc_rails():
    cfg = ConversionConfig(axes=('z',), accel_range_g=1.5, adc_min=0.0, adc_max=3.3)
    conv = Converter(cfg)
    # 1.65 + 1.5 g * 0.8 V/g = 2.85 V is full scale: just above it saturates, 2.84 V does not
    v = np.array([1.65, 2.84, 2.8501, 0.0, 3.3, 0.46])
    out = conv.convert(v[:, None])
    np.testing.assert_array_equal(out.saturated, [False, False, True, True, True, False])
    assert out.saturated_count == 3
    # ADC rail flags from the device count too, even if the value looks normal
    rail = np.array([[False], [True], [False], [False], [False], [False]])
    assert conv.convert(v[:, None], rail_mask=rail).saturated_count == 4


def test_si_passthrough_and_nan():
    conv = Converter(ConversionConfig(axes=('z',), accel_range_g=1.5))
    out = conv.convert(np.array([[1.0], [-20.0], [np.nan]]), units='m/s^2')
    np.testing.assert_array_equal(out.z[:2], np.float32([1.0, -20.0]))
    np.testing.assert_array_equal(out.saturated, [False, True, True])


@pytest.mark.parametrize('kwargs, field', [
    (dict(axes=()), 'axes'),
    (dict(axes=('x', 'x')), 'axes'),
    (dict(axes=('w',)), 'axes'),
    (dict(axes=('x',), vibration_axis='z'), 'vibration_axis'),
    (dict(accel_range_g=-1.0), 'accel_range_g'),
    (dict(calibration={'z': AxisCalibration(1.65, 0.0)}), 'z_sensitivity'),
    (dict(adc_min=3.3, adc_max=0.0), 'adc_min'),
])
def test_validation_names_field(kwargs, field):
    with pytest.raises(ConversionError, match=field):
        ConversionConfig(**kwargs).validate()
