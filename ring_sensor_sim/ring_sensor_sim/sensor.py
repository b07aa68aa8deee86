"""Measurement model of the thesis's instruments (ROS-free, switchable off).

What the rig of section 2.3 measured, and how, so a simulated recording looks like a
real one:

* **Accelerometer**: Freescale MMA7361L (Pololu carrier), +-1.5 g (800 mV/g) or
  +-6 g (206 mV/g), zero-g output Vdd/2 = 1.65 V at Vdd = 3.3 V, noise density
  350 ug/sqrt(Hz), internal low-pass filter with bandwidth 400 Hz (X, Y) and 300 Hz (Z)
  (MMA7361L data sheet, Rev 0, 04/2008, "Mechanical characteristics" table). The
  output saturates beyond the selected range (the thesis saw this at K = 1500 N/m,
  Figure 28).
* **DAQ**: NI USB-6009: 14-bit differential / 13-bit single-ended inputs, single-ended
  range +-10 V, differential ranges +-1 ... +-20 V, 48 kS/s aggregate sample rate (NI
  USB-6008/6009 user guide and specifications). The voltage is quantized over the input
  range and clipped at its rails.
* **Stroboscope**: speed reading that matches the flashing rate to the rotor (section
  2.3.1.3, up to 12,215 flashes/min). The thesis gives no accuracy; the defaults here
  (2 readings/s, 0.5 % standard deviation) are documented assumptions.

The vibration of the model (x'' of the mass M, Eq. 9) drives the ``vibration_axis``;
the other measured axes see no motion (only noise). Everything is reproducible from
``seed``. With ``enabled=False`` the accelerometer is ideal (exact model acceleration,
no range, no noise, no filter, no quantization) and the strobe returns the exact speed.

Defaults and their sources: ``ring_sensor_sim/doc/nodes.md`` ("Sensor model").
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np
from numba import njit
from scipy import signal

# STANDARD_GRAVITY [m/s^2] (9.80665, the "g" of the data sheet's mV/g): one home, the model
from .model import STANDARD_GRAVITY, ModelParameterError

__all__ = [
    'STANDARD_GRAVITY', 'AXES', 'MMA7361L_SENSITIVITY', 'MMA7361L_ZERO_G',
    'MMA7361L_NOISE_DENSITY', 'MMA7361L_BANDWIDTH_XY', 'MMA7361L_BANDWIDTH_Z',
    'USB6009_MAX_AGGREGATE_RATE', 'STROBE_MAX_FLASH_RATE', 'SensorConfig', 'AccelReading',
    'SensorModel',
]

AXES = ('x', 'y', 'z')

#: MMA7361L sensitivity [V/g] per g-Select range [g] (data sheet, typical, Vdd = 3.3 V)
MMA7361L_SENSITIVITY = {1.5: 0.800, 6.0: 0.206}
#: MMA7361L zero-g output [V] = Vdd / 2 at Vdd = 3.3 V (data sheet, typical)
MMA7361L_ZERO_G = 1.65
#: MMA7361L noise power spectral density [m/s^2 / sqrt(Hz)]: 350 ug/sqrt(Hz) (data sheet)
MMA7361L_NOISE_DENSITY = 350e-6 * STANDARD_GRAVITY
#: MMA7361L bandwidth [Hz] of the internal low-pass filter (data sheet: XY 400, Z 300)
MMA7361L_BANDWIDTH_XY = 400.0
MMA7361L_BANDWIDTH_Z = 300.0
#: NI USB-6009 maximum aggregate analog-input rate [S/s] (NI specifications)
USB6009_MAX_AGGREGATE_RATE = 48_000.0
#: stroboscope maximum flash rate [flashes/s] = 12,215 flashes/min (thesis 2.3.1.3);
#: one flash per revolution, so also the highest speed it reads [rev/s]
STROBE_MAX_FLASH_RATE = 12_215.0 / 60.0


def _err(field, value, allowed, detail=''):
    return ModelParameterError(field, value, allowed, detail)


def _finite(field, value, lo, hi, unit, lo_open=False):
    if isinstance(value, bool):
        raise _err(field, value, _rng(lo, hi, unit, lo_open), 'not a number')
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise _err(field, value, _rng(lo, hi, unit, lo_open), 'not a number') from None
    if not math.isfinite(v) or v < lo or v > hi or (lo_open and v == lo):
        raise _err(field, value, _rng(lo, hi, unit, lo_open))
    return v


def _rng(lo, hi, unit, lo_open=False):
    return f'{lo:g} {"<" if lo_open else "<="} value <= {hi:g} {unit}, finite'.strip()


@dataclass(frozen=True)
class SensorConfig:
    """Settings of the measurement chain (SI units). ``validate()`` raises
    :class:`ModelParameterError` naming the field and the allowed range."""

    #: master switch: False = ideal measurement (exact acceleration and speed)
    enabled: bool = True
    #: axes wired to the DAQ (subset of 'xyz', in any order; stored sorted)
    axes: str = 'xyz'
    #: axis aligned with the vibration (beam: 'z', section 2.3.2; ring: 'x', 2.3.3.1)
    vibration_axis: str = 'z'
    #: MMA7361L g-Select range [g]: 1.5 or 6.0 (the thesis saturated at > 6 g)
    range_g: float = 6.0
    #: [m/s^2/sqrt(Hz)] noise density (0 = no noise)
    noise_density: float = MMA7361L_NOISE_DENSITY
    #: [Hz] bandwidth of the sensor's low-pass filter for x/y and for z (0 = no filter)
    bandwidth_xy: float = MMA7361L_BANDWIDTH_XY
    bandwidth_z: float = MMA7361L_BANDWIDTH_Z
    #: order of the low-pass (1 = single pole, 2 = Butterworth)
    filter_order: int = 1
    #: [V] zero-g output voltage (data sheet: Vdd/2)
    zero_g_voltage: float = MMA7361L_ZERO_G
    #: DAQ resolution [bits] (USB-6009: 13 single-ended, 14 differential; 0 = no quantization)
    daq_bits: int = 13
    #: [V] DAQ input range +-daq_input_range (USB-6009 single-ended: 10 V)
    daq_input_range: float = 10.0
    #: stroboscope speed reading on/off (off: exact speed)
    strobe_enabled: bool = True
    #: [Hz] readings per second of the stroboscope
    strobe_rate: float = 2.0
    #: [1] relative standard deviation of a strobe reading
    strobe_noise: float = 0.005
    #: RNG seed (same seed, same inputs -> same outputs)
    seed: int = 0

    def replace(self, **changes) -> 'SensorConfig':
        """Copy with changed fields (validated)."""
        return dataclasses.replace(self, **changes).validate()

    @property
    def sensitivity(self) -> float:
        """[V/g] MMA7361L sensitivity of the selected range."""
        return MMA7361L_SENSITIVITY[float(self.range_g)]

    @property
    def range(self) -> float:
        """[m/s^2] full-scale range (0 = unlimited, when the model is switched off)."""
        return float(self.range_g) * STANDARD_GRAVITY if self.enabled else 0.0

    def bandwidth(self, axis: str) -> float:
        return self.bandwidth_z if axis == 'z' else self.bandwidth_xy

    def validate(self, sample_rate: Optional[float] = None) -> 'SensorConfig':
        """Check every field; with ``sample_rate`` [Hz] also the DAQ's aggregate rate."""
        if not isinstance(self.enabled, (bool, np.bool_)):
            raise _err('enabled', self.enabled, 'true or false')
        if not isinstance(self.strobe_enabled, (bool, np.bool_)):
            raise _err('strobe_enabled', self.strobe_enabled, 'true or false')
        axes = str(self.axes)
        if not axes or any(a not in AXES for a in axes) or len(set(axes)) != len(axes):
            raise _err('axes', self.axes, "1 to 3 distinct letters of 'xyz'")
        if self.vibration_axis not in AXES:
            raise _err('vibration_axis', self.vibration_axis, "'x', 'y' or 'z'")
        if self.vibration_axis not in axes:
            raise _err('vibration_axis', self.vibration_axis, f'one of the measured axes {axes!r}')
        if isinstance(self.range_g, bool) or self.range_g not in MMA7361L_SENSITIVITY:
            raise _err('range_g', self.range_g, '1.5 or 6.0 g (MMA7361L g-Select)')
        _finite('noise_density', self.noise_density, 0.0, 1.0, 'm/s^2/sqrt(Hz)')
        _finite('bandwidth_xy', self.bandwidth_xy, 0.0, 1e6, 'Hz')
        _finite('bandwidth_z', self.bandwidth_z, 0.0, 1e6, 'Hz')
        if isinstance(self.filter_order, bool) or self.filter_order not in (1, 2):
            raise _err('filter_order', self.filter_order, '1 or 2')
        _finite('zero_g_voltage', self.zero_g_voltage, -10.0, 10.0, 'V')
        if isinstance(self.daq_bits, bool) or int(self.daq_bits) != self.daq_bits or \
                not 0 <= int(self.daq_bits) <= 24:
            raise _err('daq_bits', self.daq_bits, 'integer 0 <= value <= 24 (0 = off)')
        _finite('daq_input_range', self.daq_input_range, 0.0, 100.0, 'V', lo_open=True)
        _finite('strobe_rate', self.strobe_rate, 0.0, 1e4, 'Hz', lo_open=True)
        _finite('strobe_noise', self.strobe_noise, 0.0, 1.0, '(fraction)')
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or self.seed < 0:
            raise _err('seed', self.seed, 'integer >= 0')
        if self.enabled and self.daq_bits:
            # the sensor's output swing (zero-g +- range) inside the DAQ's input range?
            swing = self.range_g * self.sensitivity
            if abs(self.zero_g_voltage) + swing > 100.0:  # pragma: no cover - guarded above
                raise _err('daq_input_range', self.daq_input_range, 'covering the sensor output')
        if sample_rate is not None and self.enabled and self.daq_bits:
            agg = float(sample_rate) * len(axes)
            if agg > USB6009_MAX_AGGREGATE_RATE:
                raise _err('sample_rate', sample_rate,
                           f'sample_rate * {len(axes)} axes <= {USB6009_MAX_AGGREGATE_RATE:g} S/s '
                           '(NI USB-6009 aggregate rate)',
                           'measure fewer axes, lower the rate, or set daq_bits 0 / enabled false')
        return self


@dataclass
class AccelReading:
    """One chunk of accelerometer output: float32 arrays [m/s^2] per axis (empty when
    the axis is not measured), the range [m/s^2] (0 = unlimited; rounded to float32 like
    AccelChunk.range, so ``abs(sample) >= range`` is exactly the clip test) and the number of
    sample instants at which any measured axis was at or beyond the range or the DAQ
    rail."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    range: float
    saturated_count: int
    vibration_axis: int     # 0 = x, 1 = y, 2 = z (AccelChunk.AXIS_*)


_EMPTY = np.zeros(0, dtype=np.float32)


@njit(cache=True)
def _sosfilt(sos, x, zi):
    """scipy.signal.sosfilt (direct form II transposed) for one signal, in place on x;
    zi (n_sections, 2) is updated. Compiled: the per-call overhead of scipy's version
    dominated the node's budget at 20 chunks/s x 3 axes."""
    for k in range(x.shape[0]):
        v = x[k]
        for s in range(sos.shape[0]):
            b0, b1, b2 = sos[s, 0], sos[s, 1], sos[s, 2]
            a1, a2 = sos[s, 4], sos[s, 5]
            y = b0 * v + zi[s, 0]
            zi[s, 0] = b1 * v - a1 * y + zi[s, 1]
            zi[s, 1] = b2 * v - a2 * y
            v = y
        x[k] = v


def _snap_to_range(s32, sat, side, rng):
    """Make ``abs(sample) >= range`` true exactly at the saturated samples (what a reader
    of AccelChunk checks against ``range``; ``rng`` is float32-representable, as the
    message's float32 ``range``): saturated samples read exactly +-range, while a
    quantized in-range sample that rounded up to or past range (within half a DAQ code of
    it) reads the largest float32 below range. Without this, a clipped sample quantized
    to the code just under full scale read up to one code below range."""
    hi = np.float32(rng)
    lo = np.nextafter(hi, np.float32(0.0))
    over = np.abs(s32) >= hi
    if over.any():
        s32[over & ~sat] = np.copysign(lo, s32[over & ~sat])
    if sat.any():
        s32[sat] = hi * side[sat].astype(np.float32)
    return s32


class SensorModel:
    """Accelerometer + DAQ + stroboscope for one sample rate; keeps filter and strobe
    state across chunks (call with consecutive chunks)."""

    def __init__(self, config: Optional[SensorConfig] = None, sample_rate: float = 10_000.0):
        self._fs = _finite('sample_rate', sample_rate, 0.0, 1e7, 'Hz', lo_open=True)
        self._config = None
        self._rng = None
        self._filters = {}
        self._strobe_value = math.nan
        self.configure(config or SensorConfig())

    @property
    def config(self) -> SensorConfig:
        return self._config

    @property
    def sample_rate(self) -> float:
        return self._fs

    def configure(self, config: SensorConfig):
        """Apply new settings from the next chunk on. Filter states of axes whose filter
        did not change are kept; a changed seed restarts the noise sequence."""
        if not isinstance(config, SensorConfig):
            raise _err('sensor', config, 'a SensorConfig')
        config.validate(self._fs)
        old = self._config
        if old is None or old.seed != config.seed:
            self._rng = np.random.default_rng(int(config.seed))
        filters = {}
        for axis in AXES:
            design = self._design(config, axis)
            prev = self._filters.get(axis)
            if prev is not None and design is not None and prev[0] == design[0]:
                filters[axis] = prev
            elif design is not None:
                sos = design[1]
                fc = design[0][0]
                imp = np.zeros(max(1000, int(40 * self._fs / fc)))
                imp[0] = 1.0
                gain = float(np.sum(signal.sosfilt(sos, imp) ** 2))   # noise gain sum h^2
                filters[axis] = (design[0], sos, np.zeros((sos.shape[0], 2)), gain)
        self._filters = filters
        self._config = config

    def _design(self, config, axis):
        """((fc, order), sos) of the axis's low-pass, or None (no filter)."""
        fc = config.bandwidth(axis)
        if not config.enabled or fc <= 0 or fc >= 0.45 * self._fs:
            return None
        sos = signal.butter(int(config.filter_order), fc, btype='low', fs=self._fs, output='sos')
        return ((fc, int(config.filter_order)), sos)

    def output_noise_rms(self, axis: str) -> float:
        """[m/s^2] rms noise of the sampled output: density * sqrt(ENBW) with the analog
        filter's equivalent noise bandwidth (pi/2 fc, 1st order; pi/(2 n sin(pi/2n)) fc =
        1.11 fc, 2nd-order Butterworth). Sampling without an anti-alias filter folds the
        noise above Nyquist back, so the samples keep the analog variance. No filter:
        the band is fs/2."""
        c = self._config
        if not c.enabled or c.noise_density == 0:
            return 0.0
        fc = c.bandwidth(axis)
        if fc <= 0:
            return c.noise_density * math.sqrt(self._fs / 2.0)
        n = c.filter_order
        enbw = math.pi / (2 * n * math.sin(math.pi / (2 * n))) * fc
        return c.noise_density * math.sqrt(enbw)

    def noise_std(self, axis: str) -> float:
        """[m/s^2] standard deviation of the white noise added per sample before the
        digital low-pass, scaled by the filter's noise gain (sum of h[k]^2) so the output
        rms is :meth:`output_noise_rms`."""
        rms = self.output_noise_rms(axis)
        f = self._filters.get(axis)
        if rms == 0 or f is None:
            return rms
        return rms / math.sqrt(f[3])

    def reset(self):
        """Filters at rest, strobe without a reading; the noise sequence continues."""
        for axis, (d, sos, _, gain) in list(self._filters.items()):
            self._filters[axis] = (d, sos, np.zeros((sos.shape[0], 2)), gain)
        self._strobe_value = math.nan

    # ---------------------------------------------------------------- accelerometer
    def measure_accel(self, acceleration) -> AccelReading:
        """Accelerometer + DAQ output for the true acceleration [m/s^2] of the vibrating
        mass along the vibration axis (one consecutive chunk)."""
        a = np.asarray(acceleration, dtype=float)
        c = self._config
        n = a.shape[0]
        axes = [ax for ax in AXES if ax in c.axes]
        out = dict.fromkeys(AXES, _EMPTY)
        # float32, as AccelChunk.range carries it: samples and range compare exactly
        rng = float(np.float32(c.range))
        # rows: the measured axes; the vibration drives one of them, the others see no motion
        s = np.zeros((len(axes), n))
        s[axes.index(c.vibration_axis)] = a
        if not c.enabled:
            for i, axis in enumerate(axes):
                out[axis] = s[i].astype(np.float32)
            return AccelReading(x=out['x'], y=out['y'], z=out['z'], range=0.0,
                                saturated_count=0, vibration_axis=AXES.index(c.vibration_axis))
        if n:
            sd = np.array([self.noise_std(axis) for axis in axes])
            if np.any(sd > 0):
                s += sd[:, None] * self._rng.standard_normal((len(axes), n))
            for i, axis in enumerate(axes):
                f = self._filters.get(axis)
                if f is not None:
                    row = s[i]                        # a view: filtered in place
                    _sosfilt(f[1], row, f[2])         # f[2] (state) updated in place
        # sensor range: the output saturates
        sat = np.abs(s) >= rng
        np.clip(s, -rng, rng, out=s)
        side = np.sign(s)                     # +1 / -1 at a clipped sample
        if c.daq_bits:
            s, rail = self._quantize(s)
            side = np.where(sat, side, rail)
            sat |= rail != 0
        s32 = _snap_to_range(s.astype(np.float32), sat, side, rng)
        for i, axis in enumerate(axes):
            out[axis] = s32[i]
        return AccelReading(x=out['x'], y=out['y'], z=out['z'], range=rng,
                            saturated_count=int(np.count_nonzero(sat.any(axis=0))),
                            vibration_axis=AXES.index(c.vibration_axis))

    def _quantize(self, a):
        """DAQ: acceleration -> sensor voltage -> ADC code (clipped at the rails) -> back."""
        c = self._config
        sens = c.sensitivity / STANDARD_GRAVITY          # V per m/s^2
        vr = c.daq_input_range
        levels = 2 ** int(c.daq_bits)
        lsb = 2.0 * vr / levels
        v = c.zero_g_voltage + a * sens
        code = np.floor((v + vr) / lsb + 0.5)
        rail = np.where(code >= levels - 1, 1.0, np.where(code <= 0, -1.0, 0.0))
        code = np.clip(code, 0, levels - 1)
        return ((code * lsb - vr) - c.zero_g_voltage) / sens, rail

    # -------------------------------------------------------------------- strobe
    def measure_speed(self, first_sample_index: int, angular_velocity) -> Tuple[np.ndarray, np.ndarray]:
        """Strobe reading per sample of a consecutive chunk of true speeds [rad/s].

        Returns (speed [rad/s], variance [rad^2/s^2]) arrays: exact speed with variance 0
        when the strobe (or the whole model) is off; else the reading taken at the last
        strobe instant (every 1/strobe_rate s, sample-aligned), NaN / -1 before the first
        reading or above the strobe's maximum flash rate."""
        w = np.asarray(angular_velocity, dtype=float)
        n = w.shape[0]
        c = self._config
        if not (c.enabled and c.strobe_enabled):
            return w.copy(), np.zeros(n)
        p = self._fs / c.strobe_rate              # samples between readings (may be fractional)
        i0 = int(first_sample_index)
        # reading instants I_k = floor(k p + 1/2) (absolute sample indices) in [i0, i0 + n)
        k0 = max(0, math.floor((i0 - 0.5) / p) - 1)
        k1 = math.ceil((i0 + n + 0.5) / p) + 1
        inst = np.floor(np.arange(k0, k1) * p + 0.5).astype(np.int64)
        inst = inst[(inst >= i0) & (inst < i0 + n)] - i0
        vals = w[inst].copy()
        too_fast = np.abs(vals) / (2 * math.pi) > STROBE_MAX_FLASH_RATE
        vals *= 1.0 + c.strobe_noise * self._rng.standard_normal(vals.shape[0])
        vals[too_fast] = math.nan
        held = np.concatenate(([self._strobe_value], vals))
        pick = np.searchsorted(inst, np.arange(n), side='right')   # 0 = before any new reading
        out = held[pick]
        if vals.shape[0]:
            self._strobe_value = float(vals[-1])
        finite = np.isfinite(out)
        var = np.where(finite, (c.strobe_noise * np.where(finite, out, 0.0)) ** 2, -1.0)
        return out, var
