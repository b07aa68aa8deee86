"""Replay backend: CSV and WAV reproduce the recorded samples exactly, paced as asked."""

import time

import numpy as np
import pytest
from scipy.io import wavfile

from ring_sensor_daq.device import DeviceError, DeviceNotFound, make_device


def read_all(dev, limit=10.0):
    chunks, t_end = [], time.monotonic() + limit
    while time.monotonic() < t_end:
        c = dev.read_chunk(0.05)
        if c is None:
            if dev.finished:
                break
            continue
        chunks.append(c)
    return chunks


def check_contiguous(chunks, first=0):
    index = first
    for c in chunks:
        assert c.first_sample_index == index
        assert c.device_time == pytest.approx(index / c.sample_rate)
        index += len(c)
    return index


def test_csv_exact_with_rate_comment(tmp_path):
    rng = np.random.default_rng(1)
    data = rng.normal(1.65, 0.4, (1234, 3))
    path = tmp_path / 'rec.csv'
    with open(path, 'w') as f:
        f.write('# sample_rate: 2000\n# units: V\nx,y,z\n')
        for row in data:
            f.write(','.join(repr(float(v)) for v in row) + '\n')
    dev = make_device('replay', file=str(path), chunk_size=100, rate_factor=0)
    dev.open()
    chunks = read_all(dev)
    assert check_contiguous(chunks) == 1234
    got = np.concatenate([c.samples for c in chunks])
    np.testing.assert_array_equal(got, data)           # bit-exact
    assert chunks[0].sample_rate == 2000.0 and chunks[0].channel_axes == ('x', 'y', 'z')
    assert [len(c) for c in chunks][-1] == 34


def test_csv_rate_from_time_column_si_units_and_column_order(tmp_path):
    t = np.arange(500) / 1600.0
    z = np.sin(2 * np.pi * 50 * t) * 3.0
    path = tmp_path / 'rec.csv'
    with open(path, 'w') as f:
        f.write('z,t\n')
        for a, b in zip(z, t):
            f.write(f'{float(a)!r},{float(b)!r}\n')
    dev = make_device('replay', file=str(path), chunk_size=64, rate_factor=0, units='m/s^2')
    dev.open()
    chunks = read_all(dev)
    assert chunks[0].sample_rate == pytest.approx(1600.0, rel=1e-9)
    assert chunks[0].units == 'm/s^2' and chunks[0].channel_axes == ('z',)
    np.testing.assert_array_equal(np.concatenate([c.samples[:, 0] for c in chunks]), z)


@pytest.mark.parametrize('dtype', ['float32', 'int16'])
def test_wav_exact(tmp_path, dtype):
    rng = np.random.default_rng(2)
    if dtype == 'float32':
        data = rng.normal(0.0, 1.0, (3000, 2)).astype(np.float32)
        expect = data.astype(np.float64)
    else:
        data = rng.integers(-32768, 32768, (3000, 2)).astype(np.int16)
        expect = data.astype(np.float64) / 32768.0 * 10.0    # full scale = 10 V
    path = tmp_path / 'rec.wav'
    wavfile.write(path, 8000, data)
    dev = make_device('replay', file=str(path), chunk_size=250, rate_factor=0,
                      channel_axes=('y', 'z'), wav_full_scale=10.0)
    dev.open()
    chunks = read_all(dev)
    check_contiguous(chunks)
    assert chunks[0].sample_rate == 8000.0
    np.testing.assert_array_equal(np.concatenate([c.samples for c in chunks]), expect)


def test_real_time_and_faster_pacing(tmp_path):
    path = tmp_path / 'rec.csv'
    with open(path, 'w') as f:
        f.write('# sample_rate: 1000\nz\n' + '1.65\n' * 400)   # 0.4 s of data
    for factor, expect in [(1.0, 0.4), (4.0, 0.1)]:
        dev = make_device('replay', file=str(path), chunk_size=50, rate_factor=factor)
        dev.open()
        t0 = time.monotonic()
        chunks = read_all(dev)
        elapsed = time.monotonic() - t0
        assert sum(len(c) for c in chunks) == 400
        # the last chunk is due at duration/factor; allow scheduling slack on a shared CPU
        assert expect * 0.95 <= elapsed <= expect + 0.25, (factor, elapsed)


def test_loop_keeps_index_increasing(tmp_path):
    path = tmp_path / 'rec.csv'
    with open(path, 'w') as f:
        f.write('# sample_rate: 100\nz\n' + ''.join(f'{k}\n' for k in range(30)))
    dev = make_device('replay', file=str(path), chunk_size=20, rate_factor=0, loop=True,
                      units='m/s^2')
    dev.open()
    chunks = [dev.read_chunk(0.1) for _ in range(6)]   # 20, 10 per pass of 30
    assert check_contiguous(chunks) == 90
    np.testing.assert_array_equal(np.concatenate([c.samples[:, 0] for c in chunks]),
                                  np.concatenate([np.arange(30)] * 3))


def test_bad_files_give_clear_errors(tmp_path):
    with pytest.raises(DeviceNotFound, match='does not exist'):
        make_device('replay', file=str(tmp_path / 'missing.csv')).open()
    p = tmp_path / 'norate.csv'
    p.write_text('z\n1\n2\n')
    with pytest.raises(DeviceError, match='sample rate'):
        make_device('replay', file=str(p)).open()
    p.write_text('# sample_rate: 10\na,b\n1,2\n')
    with pytest.raises(DeviceError, match='x, y, z'):
        make_device('replay', file=str(p)).open()
    p.write_text('# sample_rate: 10\nz\n1\nbanana\n')
    with pytest.raises(DeviceError, match='non-numeric'):
        make_device('replay', file=str(p)).open()
    with pytest.raises(DeviceError, match='backend'):
        make_device('usb-magic')


@pytest.mark.parametrize('value', ['abc', '0', '-100', 'nan', 'inf', ''])
def test_bad_sample_rate_line_is_refused_naming_it_and_the_file(tmp_path, value):
    p = tmp_path / 'rate.csv'
    p.write_text(f'# sample_rate: {value}\nz\n1.6\n1.7\n')
    with pytest.raises(DeviceError) as err:
        make_device('replay', file=str(p), rate_factor=0).open()
    msg = str(err.value)
    assert 'sample_rate' in msg and str(p) in msg and '> 0' in msg, msg


@pytest.mark.parametrize('value', [-100.0, float('nan'), float('inf')])
def test_bad_sample_rate_argument_is_refused(tmp_path, value):
    p = tmp_path / 'ok.csv'
    p.write_text('# sample_rate: 100\nz\n1.6\n')
    with pytest.raises(DeviceError, match='sample_rate'):
        make_device('replay', file=str(p), sample_rate=value).open()


def test_time_column_with_a_nan_gives_no_rate(tmp_path):
    p = tmp_path / 't.csv'
    p.write_text('t,z\n0.0,1\nnan,2\n0.002,3\n')
    with pytest.raises(DeviceError, match='not uniform'):
        make_device('replay', file=str(p)).open()


@pytest.mark.parametrize('bad', ['nan', 'inf', '-inf', 'NaN'])
def test_non_finite_sample_is_refused_naming_line_and_axis(tmp_path, bad):
    """Policy: a NaN/inf sample is not a measurement; the file is refused, never replayed."""
    p = tmp_path / 'gap.csv'
    p.write_text('# sample_rate: 100\n\nx,z\n1.6,1.6\n1.6,1.7\n\n1.6,' + bad + '\n1.6,1.6\n')
    with pytest.raises(DeviceError) as err:
        make_device('replay', file=str(p), rate_factor=0).open()
    msg = str(err.value)
    assert 'line 7' in msg and 'axis z' in msg and 'not finite' in msg and str(p) in msg, msg


def test_non_finite_float_wav_sample_is_refused(tmp_path):
    data = np.zeros((100, 2), dtype=np.float32)
    data[42, 1] = np.nan
    p = tmp_path / 'gap.wav'
    wavfile.write(p, 1000, data)
    with pytest.raises(DeviceError, match=r'sample 42, axis z: sample nan is not finite'):
        make_device('replay', file=str(p), channel_axes=('y', 'z')).open()
