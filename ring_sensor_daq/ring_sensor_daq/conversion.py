"""Volts -> m/s^2 for an analog accelerometer (MMA7361L), axis selection, saturation.

ROS-free. The MMA7361L is ratiometric: at Vdd = 3.3 V its zero-g output is Vdd/2 = 1.65 V
and its sensitivity is 800 mV/g in the 1.5 g range (g-Select low) or 206 mV/g in the 6 g
range (g-Select high) (Freescale MMA7361L data sheet, typical values; calibrate per axis).

    a [m/s^2] = (v - zero_g_offset) / sensitivity [V/g] * STANDARD_GRAVITY

A sample is *saturated* when |a| >= accel_range_g * g on any measured axis (the sensor's
own full scale: beyond it the output is not linear any more), or when the ADC reading sits
at a rail of the converter's input range (the reading is clipped and the true value is
unknown). ``saturated_count`` of an AccelChunk counts sample instants where any measured
axis is saturated.
"""

from dataclasses import dataclass
from typing import Dict, Optional, Sequence, Tuple

import numpy as np

# One home for the sensor constants: the simulator's measurement model.
from ring_sensor_sim.sensor import MMA7361L_SENSITIVITY, MMA7361L_ZERO_G, STANDARD_GRAVITY

AXES = ('x', 'y', 'z')

#: [V] MMA7361L supply (Pololu carrier regulator); its output spans 0 .. Vdd
MMA7361L_VDD = 2.0 * MMA7361L_ZERO_G


class ConversionError(ValueError):
    """Invalid conversion setting; message names the field, the value and what is allowed."""

    def __init__(self, field, value, allowed):
        self.field, self.value, self.allowed = field, value, allowed
        super().__init__(f'{field}={value!r} is invalid: allowed {allowed}')


def nominal_sensitivity(range_g: float) -> float:
    """[V/g] nominal MMA7361L sensitivity for its 1.5 g or 6 g range."""
    try:
        return MMA7361L_SENSITIVITY[float(range_g)]
    except KeyError:
        raise ConversionError('accel_range_g', range_g, 'one of 1.5 or 6.0 (MMA7361L g-Select)')


@dataclass(frozen=True)
class AxisCalibration:
    """Zero-g offset [V] and sensitivity [V/g] of one accelerometer axis."""

    zero_g_offset: float = MMA7361L_ZERO_G
    sensitivity: float = MMA7361L_SENSITIVITY[1.5]

    def validate(self, axis: str = ''):
        if not np.isfinite(self.zero_g_offset) or not -10.0 <= self.zero_g_offset <= 10.0:
            raise ConversionError(f'{axis}_zero_g_offset', self.zero_g_offset, '[-10, 10] V')
        if not np.isfinite(self.sensitivity) or not 1e-3 <= abs(self.sensitivity) <= 10.0:
            raise ConversionError(f'{axis}_sensitivity', self.sensitivity,
                                  '1e-3 <= |sensitivity| <= 10 V/g (negative flips the axis)')


@dataclass(frozen=True)
class ConversionConfig:
    """Which device channel carries which axis, calibration, ranges.

    axes: names of the axes carried by the device channels, in channel order
    (e.g. ('z',) for one channel wired to the sensor's Z output, or ('x', 'y', 'z')).
    vibration_axis: the axis aligned with the vibration.
    accel_range_g: sensor full scale [g]; 0 disables range saturation.
    adc_min / adc_max: [V] rails of the ADC input range (a reading at a rail is clipped).
    """

    axes: Tuple[str, ...] = ('z',)
    calibration: Optional[Dict[str, AxisCalibration]] = None
    vibration_axis: str = 'z'
    accel_range_g: float = 1.5
    adc_min: float = 0.0
    adc_max: float = MMA7361L_VDD

    def validate(self):
        if not self.axes or len(set(self.axes)) != len(self.axes) or \
                any(a not in AXES for a in self.axes):
            raise ConversionError('axes', list(self.axes),
                                  'a non-empty list of distinct names from x, y, z')
        if self.vibration_axis not in self.axes:
            raise ConversionError('vibration_axis', self.vibration_axis,
                                  f'one of the measured axes {list(self.axes)}')
        if not np.isfinite(self.accel_range_g) or not 0.0 <= self.accel_range_g <= 100.0:
            raise ConversionError('accel_range_g', self.accel_range_g, '[0, 100] g (0 = unlimited)')
        if not (np.isfinite(self.adc_min) and np.isfinite(self.adc_max)
                and self.adc_min < self.adc_max):
            raise ConversionError('adc_min/adc_max', (self.adc_min, self.adc_max),
                                  'finite with adc_min < adc_max')
        for a in self.axes:
            self.axis_calibration(a).validate(a)
        return self

    def axis_calibration(self, axis: str) -> AxisCalibration:
        cal = (self.calibration or {}).get(axis)
        if cal is None:
            sens = MMA7361L_SENSITIVITY.get(float(self.accel_range_g), MMA7361L_SENSITIVITY[1.5])
            cal = AxisCalibration(MMA7361L_ZERO_G, sens)
        return cal

    @property
    def range_si(self) -> float:
        """[m/s^2] full scale (0 = unlimited)."""
        return float(self.accel_range_g) * STANDARD_GRAVITY


@dataclass
class Converted:
    """Result of one conversion: per-axis arrays (empty if not measured) and saturation."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    saturated: np.ndarray   # bool per sample instant
    range_si: float

    @property
    def saturated_count(self) -> int:
        return int(np.count_nonzero(self.saturated))

    def axis(self, name: str) -> np.ndarray:
        return getattr(self, name)


def volts_to_accel(volts, calibration: AxisCalibration):
    """[V] -> [m/s^2] for one axis (vectorized)."""
    return (np.asarray(volts, dtype=np.float64) - calibration.zero_g_offset) \
        / calibration.sensitivity * STANDARD_GRAVITY


def accel_to_volts(accel, calibration: AxisCalibration):
    """[m/s^2] -> [V], the inverse of volts_to_accel (used by the emulator and tests)."""
    return np.asarray(accel, dtype=np.float64) / STANDARD_GRAVITY * calibration.sensitivity \
        + calibration.zero_g_offset


class Converter:
    """Converts device chunks (volts, or m/s^2 for SI replay) to AccelChunk-ready arrays."""

    def __init__(self, config: ConversionConfig):
        self.config = config.validate()
        self._cals = {a: config.axis_calibration(a) for a in config.axes}

    def convert(self, samples, units: str = 'V', rail_mask=None,
                channel_axes: Optional[Sequence[str]] = None) -> Converted:
        """samples: (n, n_channels) array. units 'V' (converted) or 'm/s^2' (passed through).

        channel_axes: axis name of each column (default: config.axes). Columns whose axis
        is not in config.axes are ignored (axis selection). rail_mask: optional bool
        (n, n_channels) array marking readings the ADC reported at a rail.
        """
        data = np.asarray(samples, dtype=np.float64)
        if data.ndim == 1:
            data = data[:, None]
        n = data.shape[0]
        channel_axes = tuple(channel_axes) if channel_axes is not None else self.config.axes
        if data.shape[1] != len(channel_axes):
            raise ConversionError('channels', data.shape[1],
                                  f'{len(channel_axes)} columns for axes {list(channel_axes)}')
        out = {a: np.zeros(0, dtype=np.float32) for a in AXES}
        saturated = np.zeros(n, dtype=bool)
        rng = self.config.range_si
        for col, axis in enumerate(channel_axes):
            if axis not in self._cals:
                continue
            column = data[:, col]
            if units == 'V':
                accel = volts_to_accel(column, self._cals[axis])
                eps = 1e-9 * (self.config.adc_max - self.config.adc_min)
                saturated |= (column <= self.config.adc_min + eps) | \
                    (column >= self.config.adc_max - eps)
            elif units == 'm/s^2':
                accel = column
            else:
                raise ConversionError('units', units, "'V' or 'm/s^2'")
            finite = np.isfinite(accel)
            saturated |= ~finite
            if rng > 0:
                saturated |= finite & (np.abs(accel) >= rng)
            if rail_mask is not None:
                saturated |= np.asarray(rail_mask, dtype=bool)[:, col]
            out[axis] = accel.astype(np.float32)
        return Converted(out['x'], out['y'], out['z'], saturated, rng)
