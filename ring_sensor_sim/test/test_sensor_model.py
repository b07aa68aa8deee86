"""Sensor model (ROS-free): expectations from the MMA7361L / NI USB-6009 data sheets and
from filter/noise theory, not from the code's own output."""

import math

import numpy as np
import pytest

from ring_sensor_sim.model import ModelParameterError
from ring_sensor_sim.sensor import (STANDARD_GRAVITY, STROBE_MAX_FLASH_RATE, SensorConfig,
                                    SensorModel)

G = STANDARD_GRAVITY
FS = 10_000.0


def _quiet(**kw):
    """No noise, no quantization, strobe off (isolate one effect)."""
    base = dict(noise_density=0.0, daq_bits=0, strobe_enabled=False)
    base.update(kw)
    return SensorConfig(**base)


def test_disabled_is_exact():
    s = SensorModel(SensorConfig(enabled=False, vibration_axis='z'), FS)
    a = 100.0 * np.sin(np.arange(1000) * 0.3)          # 10 g: no clipping when off
    r = s.measure_accel(a)
    assert np.array_equal(r.z, a.astype(np.float32))
    assert np.all(r.x == 0) and np.all(r.y == 0) and len(r.x) == 1000
    assert r.range == 0.0 and r.saturated_count == 0 and r.vibration_axis == 2
    w = np.linspace(100, 900, 1000)
    speed, var = s.measure_speed(0, w)
    assert np.array_equal(speed, w) and np.all(var == 0)


def test_unmeasured_axes_are_empty():
    s = SensorModel(_quiet(axes='x', vibration_axis='x'), FS)
    r = s.measure_accel(np.ones(10))
    assert len(r.x) == 10 and len(r.y) == 0 and len(r.z) == 0 and r.vibration_axis == 0


@pytest.mark.parametrize('axis,fc,order,enbw_factor', [
    ('z', 300.0, 1, math.pi / 2), ('x', 400.0, 1, math.pi / 2),
    ('z', 300.0, 2, math.pi / (4 * math.sin(math.pi / 4)))])
def test_noise_level_from_density_and_bandwidth(axis, fc, order, enbw_factor):
    """White noise of density 350 ug/sqrt(Hz) through the sensor's low-pass: the rms is
    density * sqrt(ENBW), ENBW = pi/2 fc for a single pole (RC), pi/(2 n sin(pi/2n)) fc
    for an n-th order Butterworth."""
    cfg = SensorConfig(daq_bits=0, strobe_enabled=False, vibration_axis=axis, seed=3,
                       filter_order=order)
    s = SensorModel(cfg, FS)
    out = np.concatenate([getattr(s.measure_accel(np.zeros(20_000)), axis) for _ in range(10)])
    expected = 350e-6 * G * math.sqrt(enbw_factor * fc)
    assert out.std() == pytest.approx(expected, rel=0.05)
    assert abs(out.mean()) < 5 * expected / math.sqrt(len(out) * 2 * enbw_factor * fc / FS)


@pytest.mark.parametrize('order', [1, 2])
def test_bandwidth_is_minus_3_db(order):
    """At the data sheet bandwidth (Z: 300 Hz) the gain is 1/sqrt(2); far below it, ~1."""
    for f, gain in ((300.0, 1 / math.sqrt(2)), (20.0, 1.0)):
        s = SensorModel(_quiet(filter_order=order), FS)
        t = np.arange(int(FS)) / FS
        out = s.measure_accel(10.0 * np.sin(2 * math.pi * f * t)).z[int(FS) // 2:]
        amp = math.sqrt(2) * out.std()
        assert amp / 10.0 == pytest.approx(gain, rel=0.02)


@pytest.mark.parametrize('range_g', [1.5, 6.0])
def test_clipping_at_range_and_saturation_count(range_g):
    """An 8/3 x range sinusoid clips at +-range; the fraction of saturated samples is
    1 - (2/pi) asin(range / amplitude)."""
    s = SensorModel(_quiet(range_g=range_g, bandwidth_z=0.0), FS)
    amp = 8.0 / 3.0 * range_g * G
    t = np.arange(20_000) / FS
    r = s.measure_accel(amp * np.sin(2 * math.pi * 10.0 * t))
    assert r.range == pytest.approx(range_g * G)
    assert np.max(np.abs(r.z)) == pytest.approx(range_g * G, rel=1e-6)
    frac = 1 - 2 / math.pi * math.asin(range_g * G / amp)
    assert r.saturated_count / 20_000 == pytest.approx(frac, abs=0.005)


@pytest.mark.parametrize('range_g,sens', [(1.5, 0.800), (6.0, 0.206)])
def test_quantization_step_of_the_daq(range_g, sens):
    """13 bits over +-10 V: 20/8192 V per code; at the MMA7361L sensitivity that is
    (20/8192) / sens g per code; the error never exceeds half a code."""
    s = SensorModel(_quiet(range_g=range_g, bandwidth_z=0.0, daq_bits=13), FS)
    lsb = 20.0 / 2 ** 13 / sens * G
    a = np.linspace(-range_g * G * 0.9, range_g * G * 0.9, 50_000)
    out = s.measure_accel(a).z.astype(float)
    steps = np.diff(np.unique(out))
    assert np.allclose(steps, lsb, rtol=1e-4)
    assert np.max(np.abs(out - a)) <= 0.5 * lsb * (1 + 1e-4)
    assert s.measure_accel(np.zeros(3)).saturated_count == 0


@pytest.mark.parametrize('range_g', [1.5, 6.0])
@pytest.mark.parametrize('noisy', [False, True])
def test_clipped_samples_read_range_after_quantization(range_g, noisy):
    """With the 13-bit DAQ, ``abs(sample) >= AccelChunk.range`` must single out exactly the
    clipped samples (a reader's clip check): clipped ones read +-range, not the code just
    under it; samples within range stay below it and within half a code of the input."""
    cfg = SensorConfig(range_g=range_g, daq_bits=13, strobe_enabled=False, seed=5,
                       noise_density=SensorConfig().noise_density if noisy else 0.0,
                       bandwidth_z=SensorConfig().bandwidth_z if noisy else 0.0)
    s = SensorModel(cfg, FS)
    rng = float(np.float32(range_g * G))       # the range as AccelChunk carries it (float32)
    t = np.arange(20_000) / FS
    # 1.2 x range, plus samples just inside and just beyond the range
    a = np.concatenate([1.2 * rng * np.sin(2 * math.pi * 7.0 * t),
                        rng * np.array([1 - 1e-9, -(1 - 1e-9), 1.0, -1.0, 1 + 1e-9])])
    r = s.measure_accel(a)
    z = r.z.astype(float)
    over = np.abs(z) >= np.float32(r.range)      # what a reader of the float32 fields sees
    assert r.range == rng
    assert np.count_nonzero(over) == r.saturated_count
    assert np.all(np.abs(z[over]) <= rng * (1 + 1e-6))
    if not noisy:
        lsb = 20.0 / 2 ** 13 / cfg.sensitivity * G
        assert np.array_equal(over, np.abs(a) >= rng)
        assert np.all(np.abs(z[~over] - a[~over]) <= 0.5 * lsb * (1 + 1e-4))
        frac = 1 - 2 / math.pi * math.asin(1 / 1.2)
        assert np.count_nonzero(over[:20_000]) / 20_000 == pytest.approx(frac, abs=0.005)


def test_daq_rail_counts_as_saturated():
    """A +-1 V input range cannot read the 1.65 V zero-g output: every sample at the rail."""
    s = SensorModel(_quiet(daq_bits=14, daq_input_range=1.0), FS)
    r = s.measure_accel(np.zeros(100))
    assert r.saturated_count == 100


def test_strobe_rate_noise_and_limit():
    fs = 100.0
    s = SensorModel(SensorConfig(strobe_rate=10.0, strobe_noise=0.005, seed=1), fs)
    w = np.full(100_00, 1000.0)
    parts = [s.measure_speed(i, w[i:i + 250]) for i in range(0, len(w), 250)]
    speed = np.concatenate([p[0] for p in parts])
    var = np.concatenate([p[1] for p in parts])
    # a new reading every fs / rate = 10 samples, held in between
    changes = np.nonzero(np.diff(speed))[0] + 1
    assert np.all(np.diff(changes) == 10)
    readings = speed[::10]
    assert readings.std() / 1000.0 == pytest.approx(0.005, rel=0.1)
    assert abs(readings.mean() - 1000.0) < 4 * 5.0 / math.sqrt(len(readings))
    assert np.allclose(var, (0.005 * speed) ** 2)
    # beyond the strobe's 12,215 flashes/min it cannot match the rotor
    too_fast = 2 * math.pi * STROBE_MAX_FLASH_RATE * 1.1
    sp, v = s.measure_speed(len(w), np.full(20, too_fast))
    assert np.all(np.isnan(sp)) and np.all(v == -1)


def test_seed_reproducible_and_chunking_invariant():
    cfg = SensorConfig(seed=7)
    a = 30.0 * np.sin(np.arange(4000) * 0.05)
    r1 = SensorModel(cfg, FS).measure_accel(a)
    r2 = SensorModel(cfg, FS).measure_accel(a)
    assert np.array_equal(r1.z, r2.z)
    r3 = SensorModel(cfg.replace(seed=8), FS).measure_accel(a)
    assert not np.array_equal(r1.z, r3.z)
    # filter state carries across chunks (noise off: identical to one long chunk)
    s_one, s_many = SensorModel(_quiet(), FS), SensorModel(_quiet(), FS)
    whole = s_one.measure_accel(a).z
    pieces = np.concatenate([s_many.measure_accel(a[i:i + 333]).z for i in range(0, 4000, 333)])
    assert np.allclose(whole, pieces, rtol=0, atol=1e-5)


@pytest.mark.parametrize('changes,field', [
    ({'range_g': 3.0}, 'range_g'),
    ({'axes': 'xq'}, 'axes'),
    ({'axes': 'x', 'vibration_axis': 'z'}, 'vibration_axis'),
    ({'noise_density': float('nan')}, 'noise_density'),
    ({'filter_order': 3}, 'filter_order'),
    ({'daq_bits': 12.5}, 'daq_bits'),
    ({'strobe_rate': 0.0}, 'strobe_rate'),
    ({'enabled': 'yes'}, 'enabled'),
])
def test_invalid_settings_name_the_field(changes, field):
    with pytest.raises(ModelParameterError) as e:
        SensorConfig(**changes).validate()
    assert e.value.field == field and field in str(e.value)


def test_aggregate_rate_of_the_daq():
    """USB-6009: 48 kS/s aggregate, so 3 axes allow at most 16 kHz per axis."""
    SensorConfig(axes='xyz').validate(16_000.0)
    with pytest.raises(ModelParameterError) as e:
        SensorModel(SensorConfig(axes='xyz'), 20_000.0)
    assert e.value.field == 'sample_rate'
    SensorModel(SensorConfig(axes='z'), 20_000.0)          # one channel: fine
